"""The path channels: the straight joint path's spheres against the depth image (components/learn/path_channels.py)."""
import numpy as np
import pytest
import torch

from components.learn.path_channels import PathChannelParams, fill_depth_holes, path_channels
from components.robot.model import RobotModel, RobotSpec
from components.robot.presets import panda_config
from tests.depth_scenes import camera_looking_at, wall_depth


@pytest.fixture(scope="module")
def robot():
    from components.planning.depth import DepthRobot

    return DepthRobot(RobotModel(RobotSpec.from_config(panda_config())))


def hand_sweep(robot):
    """A goal whose straight path sweeps the hand ~0.5 m, and a camera looking at the hand's mid-path:
    (q_start [7], q_goal [7] float32, the hand's mid-path position [3], the camera)."""
    model = robot.model
    q_start = model.q_start.numpy()
    q_goal = (q_start + np.array([1.6, 0.3, 0.0, 0.3, 0.0, -0.2, 0.0])).astype(np.float32)
    middle = q_start + 0.5 * (q_goal - q_start)
    hand_mid = model.fk_links(torch.as_tensor(middle[None], dtype=torch.float32))["panda_link7"][0, :3, 3].double().numpy()
    return q_start, q_goal, hand_mid, camera_looking_at(hand_mid)


def test_a_surface_across_the_middle_of_the_path_shows_in_its_middle_quarters(robot):
    q_start, q_goal, hand_mid, camera = hand_sweep(robot)
    uv = np.array([[5, 5], [10, 20]])
    q = np.stack([q_goal, np.full(7, np.nan, np.float32)])
    ok = np.array([True, False])
    wall = path_channels(wall_depth(camera, hand_mid), camera, robot, q_start, uv, q, ok)
    empty = path_channels(np.zeros((48, 64), np.float32), camera, robot, q_start, uv, q, ok)
    assert wall.shape == (8, 48, 64) and wall.dtype == np.float32
    gap, shell = wall[:4, 5, 5], wall[4:, 5, 5]
    assert gap[1] < 0 and gap[1] < gap[0] and gap[1] < gap[3]  # t = 3/8, 1/2: the hand inside the disc's surface
    assert shell[1] > 0
    # no return anywhere (a blanked image): every quarter clear, no shell
    np.testing.assert_array_equal(empty[:4, 5, 5], 1.0)
    np.testing.assert_array_equal(empty[4:, 5, 5], 0.0)
    # the unsolved goal and every pixel without a proposal hold nothing
    assert not wall[:, 20, 10].any() and np.count_nonzero(np.abs(wall).sum(axis=0)) == 1


def test_bad_path_channel_inputs_are_refused(robot):
    camera = camera_looking_at(np.zeros(3))
    depth = np.zeros((48, 64), np.float32)
    with pytest.raises(ValueError, match="multiple of segments"):
        PathChannelParams(samples=6, segments=4)
    with pytest.raises(ValueError, match="outside the 64x48 image"):
        path_channels(depth, camera, robot, robot.model.q_start.numpy(), [[64, 0]], np.zeros((1, 7)), [True])
    with pytest.raises(ValueError, match="NaN or inf"):
        path_channels(depth, camera, robot, robot.model.q_start.numpy(), [[0, 0]], np.full((1, 7), np.nan), [True])


def test_the_footprint_gap_sees_a_thin_object_beside_the_spheres_centres(robot):
    """A small disc beside the hand's path: in some quarter no sphere centre projects onto it, so the centre-pixel
    gap finds that quarter clear; the footprint gap (the nearest surface over each sphere's image disc) sees it.
    The footprint gap is never above the centre one (a minimum over more pixels)."""
    q_start, q_goal, hand_mid, camera = hand_sweep(robot)
    uv, q, ok = np.array([[5, 5]]), q_goal[None], np.array([True])
    depth = wall_depth(camera, hand_mid + np.array([0.0, 0.1, 0.0]), radius=0.012)
    centre = path_channels(depth, camera, robot, q_start, uv, q, ok)[:, 5, 5]
    footprint = path_channels(depth, camera, robot, q_start, uv, q, ok, PathChannelParams(footprint="all"))[:, 5, 5]
    arm = path_channels(depth, camera, robot, q_start, uv, q, ok, PathChannelParams(footprint="arm"))[:, 5, 5]
    assert depth.any()
    missed = centre[:4] == 1.0  # quarters whose centres see no return: clear
    assert missed.any() and (footprint[:4][missed] < 1.0).any()
    # more spheres read their footprint in "all" than in "arm" than at the centre: a minimum over more pixels
    assert (footprint[:4] <= arm[:4]).all() and (arm[:4] <= centre[:4]).all()
    np.testing.assert_array_equal(footprint[4:], centre[4:])  # the shell share reads the centre pixel either way
    np.testing.assert_array_equal(arm[4:], centre[4:])


def test_min_pooled_depth_is_the_nearest_return_over_each_square():
    """The separable, level-by-level pooling equals the brute-force minimum over each pixel's square at every
    level, with no return as inf; `levels` keeps the first ones."""
    from components.learn.path_channels import FOOTPRINT_HALF_WIDTHS, _min_pooled_depth

    rng = np.random.default_rng(3)
    depth = rng.uniform(0.5, 2.0, (37, 150)).astype(np.float32)
    depth[rng.random(depth.shape) < 0.97] = 0.0  # mostly no return, so that wide squares still differ
    pooled = _min_pooled_depth(torch.as_tensor(depth)).numpy()
    assert pooled.shape == (len(FOOTPRINT_HALF_WIDTHS), 37, 150)
    far = np.where(depth > 0, depth, np.inf)
    for level, k in enumerate(FOOTPRINT_HALF_WIDTHS):
        for r in range(0, depth.shape[0], 3):
            for c in range(0, depth.shape[1], 7):
                expected = far[max(r - k, 0): r + k + 1, max(c - k, 0): c + k + 1].min()
                assert pooled[level, r, c] == expected, (k, r, c)
    np.testing.assert_array_equal(_min_pooled_depth(torch.as_tensor(depth), 4).numpy(), pooled[:4])


def test_an_unknown_footprint_mode_is_refused():
    with pytest.raises(ValueError, match="footprint must be one of none, all, arm, got 'both'"):
        PathChannelParams(footprint="both")


def test_the_clearance_sees_a_surface_in_space_not_along_the_ray(robot):
    """A disc 0.15 m in front of the hand's mid-path (towards the camera) hides the hand: along the ray the gap
    says "behind a surface", but the space 0.15 m behind it is free, and the 3D clearance says so. A disc
    through the hand's mid-path gives a negative clearance there; no return at all gives 1 everywhere."""
    q_start, q_goal, hand_mid, camera = hand_sweep(robot)
    uv, q, ok = np.array([[5, 5]]), q_goal[None], np.array([True])
    params = PathChannelParams(clearance=True)
    towards_camera = camera.world_from_camera[:3, 3] - hand_mid
    front = wall_depth(camera, hand_mid + 0.15 * towards_camera / np.linalg.norm(towards_camera), radius=0.05)
    hidden = path_channels(front, camera, robot, q_start, uv, q, ok, params)
    through = path_channels(wall_depth(camera, hand_mid), camera, robot, q_start, uv, q, ok, params)
    empty = path_channels(np.zeros((48, 64), np.float32), camera, robot, q_start, uv, q, ok, params)
    assert hidden.shape == (12, 48, 64) and params.n_channels == 12
    # the first 8 channels are those without the clearance, bit for bit
    np.testing.assert_array_equal(hidden[:8], path_channels(front, camera, robot, q_start, uv, q, ok))
    gap, clearance = hidden[:4, 5, 5], hidden[8:, 5, 5]
    assert gap[1] < 0 < clearance[1]
    assert through[9, 5, 5] < 0  # t = 3/8, 1/2: the hand inside the disc's voxels
    np.testing.assert_array_equal(empty[8:, 5, 5], 1.0)


def test_holes_enclosed_by_returns_read_as_the_nearest_return_and_open_background_stays_empty():
    depth = np.full((30, 40), 1.0, dtype=np.float32)
    depth[:, 30:] = 0.0  # background beyond the table: no return over 10 columns
    depth[10:20, 10:14] = 0.6  # an object nearer than the table
    depth[10:20, 14:16] = 0.0  # its right edge invalidated (a structured-light hole, 2 px wide)
    depth[5, 5] = 0.0  # a one-pixel dropout on the table
    filled = fill_depth_holes(depth, 5)
    assert np.all(filled[10:20, 14:16] == np.float32(0.6))  # the edge hole reads as the object, not the table
    assert filled[5, 5] == np.float32(1.0)
    assert np.all(filled[:, 33:] == 0)  # farther into the open background than the window: still no return
    assert np.array_equal(filled[depth > 0], depth[depth > 0])  # returns are never changed
    assert np.array_equal(fill_depth_holes(depth, 1), depth)  # a one-pixel window fills nothing


def test_hole_window_computes_the_channels_on_the_filled_depth(robot):
    """With hole_window the channels are those of the filled image (fill_depth_holes' semantics are tested above),
    and a hole through the disc the hand crosses changes them; without holes the option changes nothing."""
    q_start, q_goal, hand_mid, camera = hand_sweep(robot)
    depth = wall_depth(camera, hand_mid, radius=0.1)
    u, v = int(camera.cx), int(camera.cy)
    holed = depth.copy()
    holed[:, u - 1:u + 2] = 0.0  # a 3-pixel column without a return through the disc's centre
    args = (camera, robot, q_start, np.array([[u, v]]), q_goal[None], np.array([True]))
    plain, filled = PathChannelParams(), PathChannelParams(hole_window=9)
    assert np.array_equal(path_channels(holed, *args, filled), path_channels(fill_depth_holes(holed, 9), *args, plain))
    assert not np.array_equal(path_channels(holed, *args, filled), path_channels(holed, *args, plain))
    assert np.array_equal(path_channels(depth, *args, filled), path_channels(depth, *args, plain))


def test_a_bad_hole_window_is_refused():
    for bad in (2, -1, 1.5, True):
        with pytest.raises(ValueError, match="hole_window"):
            PathChannelParams(hole_window=bad)


def test_path_points_say_where_the_hand_meets_a_surface(robot):
    """The fourth group (points=True): per quarter, the pixels of the arm's and the hand's sphere nearest the
    surfaces. The camera looks at the hand's mid-path and a disc lies across it: in the middle quarters the
    hand's point is the hand inside the disc, near the image centre; the first 12 channels stay as without it."""
    q_start, q_goal, hand_mid, camera = hand_sweep(robot)
    uv, q, ok = np.array([[5, 5], [10, 20]]), np.stack([q_goal, q_goal]), np.array([True, False])
    depth = wall_depth(camera, hand_mid)
    params = PathChannelParams(clearance=True, points=True)
    out = path_channels(depth, camera, robot, q_start, uv, q, ok, params)
    assert params.n_points == 8 and params.n_channels == 12 + 16 and out.shape == (28, 48, 64)
    np.testing.assert_array_equal(out[:12], path_channels(depth, camera, robot, q_start, uv, q, ok,
                                                          PathChannelParams(clearance=True)))
    points = out[12:, 5, 5].reshape(4, 2, 2)  # [quarter, arm | hand, (u', v')]
    pixels = points * np.array([64, 48]) - 0.5  # back to whole pixels
    np.testing.assert_allclose(pixels, np.round(pixels), atol=1e-4)
    assert pixels.min() >= 0 and (pixels[..., 0] <= 63).all() and (pixels[..., 1] <= 47).all()
    for quarter in (1, 2):  # t = 3/8 .. 3/4: the hand crosses the disc at the image centre
        assert np.abs(pixels[quarter, 1] - [camera.cx, camera.cy]).max() <= 6
    assert not out[:, 20, 10].any()  # the unsolved goal holds nothing
    with pytest.raises(ValueError, match="points"):
        PathChannelParams(points=1)


def _table_and_disc_depth(camera, hand_mid):
    """A horizontal plane 0.25 m below the hand's mid-path (a table) and a disc through the mid-path."""
    rays = camera.pixel_rays().reshape(-1, 3)  # camera frame, z = 1: the ray's parameter is the depth
    world_rays = rays @ camera.world_from_camera[:3, :3].T
    eye = camera.world_from_camera[:3, 3]
    down = world_rays[:, 2] < -1e-6
    depth = np.zeros(len(rays))
    depth[down] = (hand_mid[2] - 0.25 - eye[2]) / world_rays[down, 2]
    depth = depth.reshape(camera.height, camera.width).astype(np.float32)
    disc = wall_depth(camera, hand_mid, radius=0.04)
    return np.where((disc > 0) & ((depth == 0) | (disc < depth)), disc, depth)


def _goals_near_a_table_and_a_disc(robot, seed: int, n: int, params: PathChannelParams) -> tuple:
    """path_channel_values' arguments for n random goals (the hand's sweep first; ~10% unsolved) before a table and
    a disc: (depth, camera, robot, q_start, uv, q, ok, params)."""
    q_start, q_goal, hand_mid, camera = hand_sweep(robot)
    depth = _table_and_disc_depth(camera, hand_mid)
    rng = np.random.default_rng(seed)
    model = robot.model
    q = np.clip(q_start + rng.uniform(-1.2, 1.2, (n, 7)), model.lower.numpy(), model.upper.numpy()).astype(np.float32)
    q[0] = q_goal
    uv = np.stack([rng.integers(0, 64, n), rng.integers(0, 48, n)], axis=1)
    ok = rng.random(n) < 0.9
    return depth, camera, robot, q_start, uv, q, ok, params


@pytest.mark.parametrize("params", [PathChannelParams(samples=32, clearance=True), PathChannelParams(samples=8),
                                    PathChannelParams(samples=16, clearance=True, footprint="arm")],
                         ids=["default", "no-clearance", "footprint"])
def test_the_bounds_skip_lookups_but_leave_every_value(robot, params):
    """path_channel_values leaves out the spheres of a ball whose bound shows their values clipped; the channels
    are those of every sphere computed (bounds=False), bit for bit, on goals near and far from a table and a disc.
    The bounds do leave balls out here, and not all of them."""
    from components.learn.path_channels import GAP_BOUND_LEVELS, _gap_clipped_balls, _min_pooled_depth, _sphere_balls
    from components.learn.path_channels import path_channel_values

    args = _goals_near_a_table_and_a_disc(robot, seed=5, n=40, params=params)
    depth, camera, _, _, _, q, ok, _ = args
    model = robot.model
    fast, every = path_channel_values(*args), path_channel_values(*args, bounds=False)
    assert fast.dtype == every.dtype == np.float32 and (np.abs(every) < 1).any()
    np.testing.assert_array_equal(fast, every)
    balls = _sphere_balls(robot)
    assert len(balls.anchor) < len(robot.radii) and balls.sphere_ball.max() == len(balls.anchor) - 1
    centers = model.points_on_links(torch.as_tensor(q[ok]), robot.groups)  # the goals' spheres
    world = torch.as_tensor(camera.world_from_camera, dtype=torch.float32)
    clipped = _gap_clipped_balls(_min_pooled_depth(torch.as_tensor(depth), GAP_BOUND_LEVELS), centers[:, balls.anchor],
                                 balls, world[:3, :3], world[:3, 3], camera, 0.2)
    assert 0 < clipped.float().mean() < 1


def test_the_chunk_size_is_a_speed_setting_only(robot, monkeypatch):
    """Proposals go through the path channels in chunks of PATH_CHUNK_CONFIGS configurations: one proposal a chunk,
    a few, or all at once give the same channels bit for bit (the bounds switch themselves off per chunk)."""
    import components.learn.path_channels as path_module

    args = _goals_near_a_table_and_a_disc(robot, seed=11, n=30, params=PathChannelParams(samples=32, clearance=True))
    values = {}
    for configs in (32, 160, 4096):
        monkeypatch.setattr(path_module, "PATH_CHUNK_CONFIGS", configs)
        values[configs] = path_module.path_channel_values(*args)
    assert (np.abs(values[32]) < 1).any()
    np.testing.assert_array_equal(values[32], values[160])
    np.testing.assert_array_equal(values[32], values[4096])


def test_the_balls_hold_their_spheres(robot):
    """Each ball's reach covers its spheres' centres from its anchor (in the link's frame), its radius the largest
    of them; no ball spans two links."""
    from components.learn.path_channels import BALL_REACH, _sphere_balls

    balls = _sphere_balls(robot)
    local = torch.cat([points for _, points in robot.groups]).double()
    links = np.array(robot.sphere_links)
    for b, anchor in enumerate(balls.anchor.tolist()):
        members = (balls.sphere_ball == b).numpy()
        assert members[anchor] and len(set(links[members])) == 1
        apart = (local[members] - local[anchor]).norm(dim=1)
        assert apart.max() <= balls.reach[b] <= BALL_REACH + 1e-3
        assert float(balls.radius[b]) == pytest.approx(float(robot.radii[members].max()))


def test_the_gripper_links_can_have_a_tighter_sphere_fit_of_their_own(robot):
    """DepthRobot(hand_params=...): the gripper links' spheres from their own (tighter) fit, the arm's unchanged."""
    from components.collision.fast_params import FastParams
    from components.planning.depth import DepthRobot

    tight = DepthRobot(robot.model, None, FastParams(protrusion=0.01, sphere_spacing=0.004))
    names, tight_names = np.array(robot.sphere_links), np.array(tight.sphere_links)
    gripper = set(robot.model.gripper_links)
    arm, tight_arm = ~np.isin(names, list(gripper)), ~np.isin(tight_names, list(gripper))
    assert list(names[arm]) == list(tight_names[tight_arm])
    np.testing.assert_array_equal(robot.radii[torch.as_tensor(arm)].numpy(), tight.radii[torch.as_tensor(tight_arm)].numpy())
    assert (~tight_arm).sum() > (~arm).sum()  # more, smaller spheres on the hand and fingers
    assert tight.radii[torch.as_tensor(~tight_arm)].max() <= robot.radii[torch.as_tensor(~arm)].max()
    assert tight.gripper_mask.sum() == (~tight_arm).sum()


def test_the_path_settings_name_the_gripper_fit_they_read():
    """PathChannelParams.hand_protrusion: 0 keeps the checker's fit (no hand_params), else a fit at that protrusion
    on a grid fine enough for it; out of range is refused."""
    from components.learn.path_params import PathChannelParams

    assert PathChannelParams().hand_fit() is None
    fit = PathChannelParams(hand_protrusion=0.008).hand_fit()
    assert fit.protrusion == pytest.approx(0.008) and fit.sphere_spacing == pytest.approx(0.0032)
    with pytest.raises(ValueError, match="hand_protrusion"):
        PathChannelParams(hand_protrusion=-0.01)
