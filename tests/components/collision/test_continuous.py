"""The continuous-time proof between waypoints: it catches what the waypoints miss, and what it proves
holds under a dense check."""
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh

from components.collision.checker import RobotCollisionChecker
from components.collision.continuous import BETWEEN_WAYPOINTS, PROVEN, SegmentCertifier, motion_bounds
from components.collision.fast import FastCollisionChecker
from components.planning import SnapParams, prune_gripper, snap_plan_check
from components.planning.snap import linear_waypoints, waypoint_counts
from components.robot.ik import IKParams, solve_ik
from components.robot.model import RobotModel, RobotSpec
from components.robot.presets import panda_config

sys.path.insert(0, str(Path(__file__).parents[1] / "planning"))
from scene import tabletop_scene, top_down_grasps  # noqa: E402


@pytest.fixture(scope="module")
def model():
    return RobotModel(RobotSpec.from_config(panda_config()))


def test_motion_bounds_hold_for_sampled_segments(model):
    checker = RobotCollisionChecker(model, [])
    R = motion_bounds(checker)  # [L, dof]
    rng = np.random.default_rng(0)
    q0 = model.random_configurations(200, 1)
    q1 = q0 + torch.as_tensor(rng.uniform(-0.2, 0.2, q0.shape), dtype=q0.dtype)
    ts = torch.linspace(0, 1, 9, dtype=q0.dtype)
    for i, geometry in enumerate(checker.geometry):
        v = np.asarray(geometry.hull.vertices)
        bound = (np.abs((q1 - q0).numpy()) * R[i]).sum(axis=1)  # [n]
        start = checker.link_poses(q0)[:, i]
        for t in ts:
            pose = checker.link_poses(q0 + t * (q1 - q0))[:, i]
            moved = np.linalg.norm((v @ pose[:, :3, :3].transpose(0, 2, 1) + pose[:, None, :3, 3])
                                   - (v @ start[:, :3, :3].transpose(0, 2, 1) + start[:, None, :3, 3]), axis=2).max(axis=1)
            assert (moved <= t.item() * bound + 1e-5).all(), checker.links[i]


def _blocked_between_waypoints(model, checker_kind):
    """A small cube where the hand passes halfway between waypoints 0 and 1 of a coarse path."""
    q_start = model.q_start.numpy()
    q_goal = q_start + np.array([1.8, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], dtype=np.float32)
    middle = q_start + 0.125 * (q_goal - q_start)  # halfway along the first of 4 segments (step 0.45 rad)
    centre = model.fk_links(torch.as_tensor(middle)[None])["panda_link7"][0, :3, 3].double().numpy()
    cube = trimesh.creation.box((0.01, 0.01, 0.01))
    cube.apply_translation(centre)
    exact = RobotCollisionChecker(model, [cube])
    checker = exact if checker_kind == "exact" else FastCollisionChecker(model, [cube], exact=exact)
    return checker, q_start, q_goal


@pytest.mark.parametrize("kind", ["exact", "fast"])
def test_a_cube_between_two_waypoints_is_caught(model, kind):
    checker, q_start, q_goal = _blocked_between_waypoints(model, kind)
    step = 0.45
    waypoints, _ = linear_waypoints(q_start, q_goal[None], waypoint_counts(q_start, q_goal[None], step))
    assert len(waypoints) == 5 and checker.path_first_collision(waypoints) == -1  # the waypoints miss it
    dense, _ = linear_waypoints(q_start, q_goal[None], waypoint_counts(q_start, q_goal[None], 0.005))
    assert checker.path_first_collision(dense) >= 0  # it is there
    args = (checker, q_start, q_goal[None], np.ones(1, bool), np.zeros(1, bool))
    discrete = snap_plan_check(*args, SnapParams(step, continuous=False))
    proven = snap_plan_check(*args, SnapParams(step))
    assert discrete.reachable.tolist() == [True] and discrete.continuous is None
    assert proven.reachable.tolist() == [False] and proven.reason.tolist() == [3]
    assert proven.continuous.tolist() == [BETWEEN_WAYPOINTS] and proven.first_collision.tolist() == [1]


def test_free_space_paths_are_proven(model):
    checker = FastCollisionChecker(model, [])
    q_start = model.q_start.numpy()
    q = (model.q_start + torch.tensor([[0.5, 0.2, -0.3, 0.4, 0.1, 0.3, -0.5], [0.0] * 7])).numpy().astype(np.float32)
    result = snap_plan_check(checker, q_start, q, np.ones(2, bool), np.zeros(2, bool))
    assert result.reachable.tolist() == [True, True] and result.continuous.tolist() == [PROVEN, PROVEN]


def test_what_is_proven_holds_under_a_dense_check(model):
    meshes = tabletop_scene()
    exact = RobotCollisionChecker(model, meshes)
    checker = FastCollisionChecker(model, meshes, exact=exact)
    poses = top_down_grasps(120, seed=2)
    ik = solve_ik(model, poses, IKParams())
    pruned = prune_gripper(checker, poses)
    q_start = model.q_start.numpy()
    result = snap_plan_check(checker, q_start, ik.q, ik.ok, pruned, SnapParams(0.05))
    proven = np.nonzero(result.continuous == PROVEN)[0]
    assert proven.size >= 10
    for i in proven[:25]:  # 40 sub-steps per waypoint step: nothing touches
        dense, _ = linear_waypoints(q_start, ik.q[i : i + 1], waypoint_counts(q_start, ik.q[i : i + 1], 0.05 / 40))
        assert exact.path_first_collision(dense) == -1
    certifier = SegmentCertifier(checker)
    assert certifier.R_pair.shape == (len(exact.self_pair_ids), model.dof)


def test_both_checkers_satisfy_the_collision_checker_protocol(model):
    from components.collision import CollisionChecker

    exact = RobotCollisionChecker(model, [])
    assert isinstance(exact, CollisionChecker) and isinstance(FastCollisionChecker(model, [], exact=exact), CollisionChecker)
