"""The depth image's occupancy (components/planning/depth.py): its clearance lookup and the bound over a ball."""
import numpy as np
import torch

from components.planning.depth import DepthOccupancy, DepthSnapParams
from tests.depth_scenes import camera_looking_at, wall_depth


def test_the_ball_bound_is_below_the_clearance_everywhere_in_the_ball():
    """clearance_bound(p, reach) <= clearance(x) for points x within reach of p: inside the grid, outside it and
    beyond the occupied box; and it is no empty bound (positive for balls far from the surface)."""
    target = np.array([0.5, 0.0, 0.3])
    camera = camera_looking_at(target)
    depth = np.maximum(wall_depth(camera, target, radius=0.2), 0)
    occupancy = DepthOccupancy(depth, camera, DepthSnapParams(voxel=0.01, thickness=0.03, pad=0.0))
    rng = np.random.default_rng(0)
    centres = torch.as_tensor(target + rng.uniform(-0.6, 0.6, (400, 3)), dtype=torch.float32)
    reach = torch.as_tensor(rng.uniform(0.0, 0.15, 400), dtype=torch.float32)
    bound = occupancy.clearance_bound(centres, reach)  # [400]
    for _ in range(30):
        direction = torch.as_tensor(rng.normal(size=(400, 3)), dtype=torch.float32)
        direction = direction / direction.norm(dim=1, keepdim=True)
        inside = centres + direction * reach[:, None] * torch.as_tensor(rng.uniform(0, 1, (400, 1)), dtype=torch.float32)
        assert (occupancy.clearance(inside) >= bound - 1e-5).all()
    assert (bound > 0.1).any() and (bound < 0.05).any()
    assert (occupancy.clearance_bound(centres, torch.zeros(400)) <= occupancy.clearance(centres) + 1e-6).all()
