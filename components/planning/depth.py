"""depth_snap: the snap path checked against the scene as the depth image shows it (no meshes).

Inputs: the depth image (metres along the camera z axis, 0 = no return), the camera (intrinsics and
world_from_camera) and the robot. Occupancy: a voxel (centre x, camera-frame depth z_x, pixel (u, v)
where x projects) is occupied when the pixel has a return d > 0 and d <= z_x <= d + thickness: the
visible surfaces and `thickness` of space behind them. Everything else (free space in front of the
surfaces, pixels without a return, space outside the view or deeper than thickness) is free. The grid
spans the back-projected points' box plus thickness and pad, so it holds every occupied voxel.

Collision of a robot sphere (centre c, radius r; the same conservative spheres as collision=fast,
fitted to the URDF's collision hulls): an occupied voxel centre lies within r + voxel * sqrt(3) / 2 of
c, evaluated conservatively as max(EDT(node nearest c) - |c - node|, distance to the occupied voxels'
box) <= r + voxel * sqrt(3) / 2, where EDT is the exact Euclidean distance transform to the occupied
voxel centres. Self-collision is the exact check (FCL
behind the sphere broad phase, robot only). Reasons: 1 no IK (the ik artifact), 2 the gripper links
at the goal configuration touch the occupancy, 3 any link along the path (or self-collision), else 0.
"""
from __future__ import annotations

import time

import numpy as np
import torch

from components.planning.params import DepthSnapParams  # noqa: F401  (re-exported)
from components.planning.snap import (GRIPPER_IN_COLLISION, NO_IK, PATH_IN_COLLISION, REACHABLE, PlanCheckResult,
                                      linear_waypoints, waypoint_counts)


def back_project(depth: np.ndarray, camera) -> np.ndarray:
    """[n, 3] world points of the pixels with a return (the contract's pixel-centre rays)."""
    depth = np.asarray(depth, dtype=np.float64)
    v, u = np.nonzero(depth > 0)
    z = depth[v, u]
    cam = np.stack([(u + 0.5 - camera.cx) / camera.fx * z, (v + 0.5 - camera.cy) / camera.fy * z, z], axis=1)
    world = camera.world_from_camera
    return cam @ world[:3, :3].T + world[:3, 3]


class DepthOccupancy:
    """Voxel occupancy from one depth image and its distance transform, as a torch lookup."""

    def __init__(self, depth: np.ndarray, camera, params: DepthSnapParams, device="cpu", dtype=torch.float32,
                 crop: tuple[np.ndarray, np.ndarray] | None = None):
        """crop: a world box (lo [3], hi [3]); the surfaces outside it are left out (the grid then spans only
        what lies inside), for callers whose queries all lie in that box less a margin they chose."""
        from scipy.ndimage import distance_transform_edt

        self.params = params
        depth = np.asarray(depth, dtype=np.float64)
        points = back_project(depth, camera)
        if crop is not None:
            points = points[((points >= np.asarray(crop[0])) & (points <= np.asarray(crop[1]))).all(axis=1)]
        voxel = params.voxel
        if len(points) == 0:
            self.occupied = np.zeros((1, 1, 1), dtype=bool)
            origin = np.zeros(3)
            distance = np.full((1, 1, 1), np.inf)
        else:
            grow = params.thickness + params.pad
            origin = points.min(0) - grow
            shape = np.ceil((points.max(0) + grow - origin) / voxel).astype(int) + 1
            axes = [origin[i] + voxel * np.arange(shape[i]) for i in range(3)]
            nodes = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
            camera_from_world = np.linalg.inv(camera.world_from_camera)
            cam = nodes @ camera_from_world[:3, :3].T + camera_from_world[:3, 3]
            z = cam[:, 2]
            front = z > 1e-6
            u = np.full(len(nodes), -1)
            v = np.full(len(nodes), -1)
            u[front] = np.floor(cam[front, 0] / z[front] * camera.fx + camera.cx).astype(np.int64)
            v[front] = np.floor(cam[front, 1] / z[front] * camera.fy + camera.cy).astype(np.int64)
            inside = front & (u >= 0) & (u < depth.shape[1]) & (v >= 0) & (v < depth.shape[0])
            surface = np.zeros(len(nodes))
            surface[inside] = depth[v[inside], u[inside]]
            occupied = inside & (surface > 0) & (z >= surface) & (z <= surface + params.thickness)
            self.occupied = occupied.reshape(shape)
            distance = distance_transform_edt(~self.occupied) * voxel if self.occupied.any() else np.full(shape, np.inf)
        self.origin_np, self.shape = origin, self.occupied.shape
        self.distance = torch.as_tensor(distance.reshape(-1), device=device, dtype=dtype)
        self.origin = torch.as_tensor(origin, device=device, dtype=dtype)
        self._max_index = torch.as_tensor(np.array(self.shape) - 1, device=device)
        self._strides = torch.as_tensor([self.shape[1] * self.shape[2], self.shape[2], 1], device=device)
        filled = np.argwhere(self.occupied)
        lo = origin + voxel * (filled.min(0) if len(filled) else np.zeros(3))
        hi = origin + voxel * (filled.max(0) if len(filled) else np.zeros(3))
        self._lo = torch.as_tensor(lo, device=device, dtype=dtype)  # box of the occupied voxel centres
        self._hi = torch.as_tensor(hi, device=device, dtype=dtype)

    def clearance(self, points: torch.Tensor) -> torch.Tensor:
        """[..., 3] -> [...]: a lower bound of the distance to the nearest occupied voxel centre, the larger
        of EDT(nearest node, clamped into the grid) - |x - node| and the distance to the occupied box."""
        voxel = self.params.voxel
        index = torch.round((points - self.origin) / voxel).long()
        index = torch.minimum(index.clamp_min(0), self._max_index)
        node = self.origin + index.to(points.dtype) * voxel
        grid = self.distance[(index * self._strides).sum(-1)] - (points - node).norm(dim=-1)
        return torch.maximum(grid, self._box_distance(points))

    def _box_distance(self, points: torch.Tensor) -> torch.Tensor:
        """[..., 3] -> [...]: the distance to the occupied voxel centres' box (0 inside it)."""
        zero = torch.zeros((), device=points.device, dtype=points.dtype)
        return torch.maximum(torch.maximum(self._lo - points, points - self._hi), zero).norm(dim=-1)

    def clearance_bound(self, points: torch.Tensor, reach: torch.Tensor) -> torch.Tensor:
        """points [..., 3], reach [...] (metres) -> [...]: a lower bound of clearance(x) for every x within reach of
        the point, so that a caller can skip the points of a ball whose bound already decides. With d the exact
        distance to the occupied centres (1-Lipschitz, d >= clearance everywhere) and n(x) the node clearance(x)
        reads: clearance(x) >= D[n(x)] - |x - n(x)| >= d(x) - 2 h (h = voxel sqrt(3) / 2) where n(x) is not clamped,
        so >= clearance(p) - reach - 2 h where the whole ball lies inside the grid; and clearance(x) >= box(x) >=
        box(p) - reach everywhere (the distance to the occupied box is 1-Lipschitz). Exact arithmetic: the caller
        leaves a margin for float rounding."""
        voxel = self.params.voxel
        far = self.origin + self._max_index.to(points.dtype) * voxel
        inside = ((points - self.origin).amin(-1) >= reach) & ((far - points).amin(-1) >= reach)
        box = self._box_distance(points)
        near = self.clearance(points) - 2 * voxel * float(np.sqrt(3) / 2)
        return torch.where(inside, torch.maximum(near, box), box) - reach

    def spheres_collide(self, centers: torch.Tensor, radii: torch.Tensor) -> torch.Tensor:
        """centers [..., S, 3], radii [S] -> [...] bool: any sphere touches an occupied voxel."""
        reach = radii + self.params.voxel * np.sqrt(3) / 2
        return (self.clearance(centers) <= reach).any(dim=-1)


class DepthRobot:
    """The robot's spheres (collision=fast's fit; hand_params: the gripper links' own) and an exact self-collision
    checker (robot only)."""

    def __init__(self, model, fast_params=None, hand_params=None):
        from components.collision.fast import FastCollisionChecker, fit_link

        self.model = model
        self.self_checker = FastCollisionChecker(model, [], fast_params)  # no environment: self-collision only
        spheres = self.self_checker.spheres
        if hand_params is not None:  # the gripper's links with a fit of their own (a tighter one), the arm's as above
            geometry = dict(zip(self.self_checker.links, self.self_checker.exact.geometry))
            spheres = {**spheres, **{link: fit_link(geometry[link], hand_params) for link in model.gripper_links}}
        groups = model.attachment_points({link: s.centers for link, s in spheres.items()})
        self.groups = [(joint, points) for joint, points, _ in groups]
        names = [n for _, _, ns in groups for n in ns]
        self.sphere_links = names  # [S] each sphere's link (a link's spheres are consecutive: one group each)
        radius = {link: list(s.radii) for link, s in spheres.items()}
        taken = {link: 0 for link in spheres}
        radii = []
        for n in names:
            radii.append(radius[n][taken[n]])
            taken[n] += 1
        self.radii = torch.as_tensor(np.array(radii), device=model.device, dtype=model.dtype)
        gripper = set(model.gripper_links)
        self.gripper_mask = torch.as_tensor([n in gripper for n in names], device=model.device)

    def occupancy_hits(self, occupancy: DepthOccupancy, q: torch.Tensor, gripper_only: bool = False) -> torch.Tensor:
        centers = self.model.points_on_links(q, self.groups)  # [N, S, 3]
        if gripper_only:
            return occupancy.spheres_collide(centers[:, self.gripper_mask], self.radii[self.gripper_mask])
        return occupancy.spheres_collide(centers, self.radii)


def depth_snap_plan_check(model, depth: np.ndarray, camera, q_start, q, ik_ok, params: DepthSnapParams | None = None,
                          robot: DepthRobot | None = None) -> PlanCheckResult:
    """Labels from the depth image, the camera and the robot only (see the module docstring)."""
    params = params or DepthSnapParams()
    started = time.perf_counter()
    robot = robot or DepthRobot(model)
    occupancy = DepthOccupancy(depth, camera, params, device=model.device, dtype=model.dtype)
    q = np.asarray(q, dtype=np.float32)
    m = len(q)
    q_start = np.asarray(q_start, dtype=np.float32).reshape(-1)
    ik_ok = np.asarray(ik_ok, dtype=bool) & np.isfinite(q).all(axis=1)
    reason = np.zeros(m, dtype=np.uint8)
    reason[~ik_ok] = NO_IK
    first_collision = np.full(m, -1, dtype=np.int32)
    n_waypoints = np.zeros(m, dtype=np.int32)
    solved = np.nonzero(ik_ok)[0]
    with torch.no_grad():
        if solved.size:
            goal = torch.as_tensor(q[solved], device=model.device, dtype=model.dtype)
            reason[solved[robot.occupancy_hits(occupancy, goal, gripper_only=True).cpu().numpy()]] = GRIPPER_IN_COLLISION
        todo = np.nonzero(reason == 0)[0]
        if todo.size:
            counts = waypoint_counts(q_start, q[todo], params.max_joint_step)
            n_waypoints[todo] = counts
            ends, begin = np.cumsum(counts), 0
            robot.self_checker.stats = type(robot.self_checker.stats)()
            while begin < todo.size:
                end = int(np.searchsorted(ends, (ends[begin - 1] if begin else 0) + params.chunk_waypoints, side="right"))
                end = max(end, begin + 1)
                waypoints, path_index = linear_waypoints(q_start, q[todo[begin:end]], counts[begin:end])
                hits = robot.occupancy_hits(occupancy, torch.as_tensor(waypoints, device=model.device)).cpu().numpy()
                starts = np.concatenate([[0], np.cumsum(counts[begin:end])[:-1]])
                step = np.arange(len(path_index)) - starts[path_index]
                first_depth = np.full(end - begin, np.iinfo(np.int64).max)
                np.minimum.at(first_depth, path_index[hits], step[hits])
                first_self = robot.self_checker.first_collisions(waypoints, path_index, end - begin, reset_stats=False)
                first = np.where(first_self >= 0, np.minimum(first_self, first_depth), first_depth)
                hit = first < np.iinfo(np.int64).max
                first_collision[todo[begin:end][hit]] = first[hit]
                reason[todo[begin:end][hit]] = PATH_IN_COLLISION
                begin = end
    return PlanCheckResult(reachable=reason == REACHABLE, reason=reason, first_collision=first_collision,
                           n_waypoints=n_waypoints, seconds=time.perf_counter() - started, n_path_checked=int(todo.size))
