import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh

from components.collision.checker import RobotCollisionChecker
from components.planning import PlanCheckResult, SnapParams, prune_gripper, snap_plan_check
from components.planning.snap import linear_waypoints, waypoint_counts
from components.robot.ik import IKParams, solve_ik
from components.robot.model import RobotModel, RobotSpec
from components.robot.presets import panda_config

sys.path.insert(0, str(Path(__file__).parent))
from scene import tabletop_scene, top_down_grasps  # noqa: E402


@pytest.fixture(scope="module")
def model():
    return RobotModel(RobotSpec.from_config(panda_config()))


def test_params():
    assert SnapParams.from_dict({"max_joint_step": "0.1"}).max_joint_step == 0.1
    with pytest.raises(ValueError, match="unknown keys"):
        SnapParams.from_dict({"step": 0.1})
    with pytest.raises(ValueError):
        SnapParams.from_dict({"max_joint_step": 0})


def test_waypoints_are_linear_with_bounded_steps(model):
    q_start = model.q_start.numpy()
    q = np.stack([q_start + 0.123, q_start, q_start - np.array([0, 0, 0, 0.5, 0, 0, 0], dtype=np.float32)]).astype(np.float32)
    counts = waypoint_counts(q_start, q, 0.05)
    assert counts.tolist() == [4, 1, 11]
    waypoints, path_index = linear_waypoints(q_start, q, counts)
    for p in range(3):
        w = waypoints[path_index == p]
        assert (w[0] == q_start).all() and (w[-1] == q[p]).all()
        assert (np.abs(np.diff(w, axis=0)) <= 0.05 + 1e-6).all()


def test_reasons(model):
    q_start = model.q_start.numpy()
    q_goal = q_start + np.array([0.8, 0.3, 0.0, 0.3, 0.0, -0.2, 0.0], dtype=np.float32)
    # A box blocking the path midway: at the hand's position on the middle waypoint.
    n = int(waypoint_counts(q_start, q_goal[None], 0.05)[0])
    middle = q_start + 0.5 * (q_goal - q_start)
    centre = model.fk_links(torch.as_tensor(middle)[None])["panda_link7"][0, :3, 3].double().numpy()
    blocker = trimesh.creation.box((0.05, 0.05, 0.05))
    blocker.apply_translation(centre)
    checker = RobotCollisionChecker(model, [blocker])
    tcp_goal = model.tcp_pose(torch.as_tensor(q_goal)[None])[0].double().numpy()
    tcp_start = model.tcp_pose(model.q_start)[0].double().numpy()
    nan_row = np.full(7, np.nan, dtype=np.float32)
    q = np.stack([q_goal, nan_row, q_start, q_start]).astype(np.float32)
    ik_ok = np.array([True, False, True, True])
    # grasp 3 sits at q_start but is declared pruned (its gripper "in collision")
    poses = np.stack([tcp_goal, tcp_goal, tcp_start, tcp_start])
    pruned = prune_gripper(checker, poses)
    assert not pruned.any()
    pruned[3] = True
    result = snap_plan_check(checker, q_start, q, ik_ok, pruned, SnapParams(0.05))
    assert isinstance(result, PlanCheckResult)
    assert result.reason.tolist() == [3, 1, 0, 2]
    assert result.reachable.tolist() == [False, False, True, False]
    assert result.reason.dtype == np.uint8 and result.first_collision.dtype == np.int32 and result.n_waypoints.dtype == np.int32
    assert 0 < result.first_collision[0] < n - 1 and abs(result.first_collision[0] - n // 2) <= n // 4
    assert result.first_collision[1:].tolist() == [-1, -1, -1]
    assert result.n_waypoints[0] == n and result.n_waypoints[2] == 1
    assert checker.path_first_collision(linear_waypoints(q_start, q_goal[None], np.array([n]))[0]) == result.first_collision[0]
    # Without the blocker the same path is free.
    free = snap_plan_check(RobotCollisionChecker(model, []), q_start, q[:1], ik_ok[:1], np.zeros(1, bool))
    assert free.reason.tolist() == [0]


def test_tabletop_pipeline_small(model):
    checker = RobotCollisionChecker(model, tabletop_scene())
    poses = top_down_grasps(150, seed=1)
    ik = solve_ik(model, poses, IKParams())
    pruned = prune_gripper(checker, poses)
    result = snap_plan_check(checker, model.q_start.numpy(), ik.q, ik.ok, pruned)
    counts = np.bincount(result.reason, minlength=4)
    assert counts[0] > 0 and counts.sum() == 150
    # A grasp below the table top is always pruned.
    sunk = poses[:1].copy()
    sunk[0, :3, 3] = [0.9, -0.4, -0.02]
    assert prune_gripper(checker, sunk)[0]
    # Reason-3 labels found at the waypoints really collide at first_collision and not before (checked one
    # path at a time); those found by the continuous-time proof (between waypoints, or unproven) are free at
    # every waypoint before first_collision's.
    for i in np.nonzero(result.reason == 3)[0][:8]:
        w, _ = linear_waypoints(model.q_start.numpy(), ik.q[i : i + 1], result.n_waypoints[i : i + 1])
        if result.continuous[i] == 0:
            assert checker.path_first_collision(w) == result.first_collision[i]
        else:
            assert checker.path_first_collision(w) == -1 and 0 < result.first_collision[i] < len(w)
        assert checker.path_first_collision(w[: result.first_collision[i]]) == -1
