"""The label planners ik_any_free, snap_multi and depth_snap on hand-built cases, and label_noise."""
import inspect

import numpy as np
import pytest
import torch
import trimesh

from components.collision.checker import RobotCollisionChecker
from components.collision.fast import FastCollisionChecker
from components.planning import (DepthSnapParams, candidate_solutions, depth_snap_plan_check, ik_any_free_plan_check,
                                 label_noise, snap_multi_plan_check, snap_plan_check)
from components.planning.snap import waypoint_counts
from components.robot.ik import IKParams, solve_ik, solve_ik_multi
from components.robot.model import RobotModel, RobotSpec
from components.robot.presets import panda_config
from tests.depth_scenes import camera_looking_at, wall_depth


@pytest.fixture(scope="module")
def model():
    return RobotModel(RobotSpec.from_config(panda_config()))


def _box_at(center, size=0.05):
    box = trimesh.creation.box((size, size, size))
    box.apply_translation(center)
    return box


def _hand(model, q, link="panda_link7"):
    return model.fk_links(torch.as_tensor(np.asarray(q, np.float32))[None])[link][0, :3, 3].double().numpy()


def test_solve_ik_multi(model):
    targets = model.tcp_pose(model.random_configurations(40, seed=3))
    params = IKParams()
    multi = solve_ik_multi(model, targets, 4, params)
    assert multi.q.shape == (40, 4, 7) and multi.ok.shape == (40, 4) and multi.ok[:, 0].mean() > 0.5
    assert np.isnan(multi.q[~multi.ok]).all()
    q = torch.as_tensor(multi.q[multi.ok])
    reached = model.tcp_pose(q)
    goal = targets[:, None].expand(-1, 4, -1, -1)[torch.as_tensor(multi.ok)]
    assert (reached[:, :3, 3] - goal[:, :3, 3]).norm(dim=1).max() <= params.position_tolerance
    assert model.within_limits(q).all()
    again = solve_ik_multi(model, targets, 4, params)
    assert np.array_equal(np.nan_to_num(again.q, nan=9), np.nan_to_num(multi.q, nan=9))
    # start 0 is q_start, as solve_ik's first start: the same solution where that start succeeds
    single = solve_ik(model, targets, IKParams(restarts=0))
    both = single.ok & multi.ok[:, 0]
    assert both.any() and np.allclose(single.q[both], multi.q[both, 0], atol=1e-3)  # float rounding differs by batch


def test_candidates_drop_duplicates():
    q_ik = np.array([[0.1] * 7, [np.nan] * 7], dtype=np.float32)
    q_multi = np.array([[[0.1] * 7, [0.5] * 7], [[0.2] * 7, [np.nan] * 7]], dtype=np.float32)
    q, ok = candidate_solutions(q_ik, np.array([True, False]), q_multi, np.array([[True, True], [True, False]]))
    assert ok.tolist() == [[True, False, True], [False, True, False]]


def test_ik_any_free_and_snap_multi_reasons(model):
    q_start = model.q_start.numpy()
    q_a = (q_start + np.array([0.8, 0.3, 0.0, 0.3, 0.0, -0.2, 0.0])).astype(np.float32)
    q_b = (q_start + np.array([-0.8, 0.3, 0.0, 0.3, 0.0, -0.2, 0.0])).astype(np.float32)
    # a box at candidate a's hand blocks a's goal (and its path), not b's
    checker = RobotCollisionChecker(model, [_box_at(_hand(model, q_a))])
    nan = np.full(7, np.nan, np.float32)
    q_cands = np.stack([np.stack([q_a, q_b]), np.stack([q_a, nan]), np.stack([nan, nan]), np.stack([q_b, nan])])
    ok = np.isfinite(q_cands).all(axis=2)
    pruned = np.array([False, False, False, True])
    any_free = ik_any_free_plan_check(checker, q_cands, ok, pruned)
    assert any_free.reason.tolist() == [0, 3, 1, 2]
    assert any_free.solution.tolist() == [1, 0, -1, -1] and any_free.first_collision.tolist() == [-1, 0, -1, -1]
    assert np.allclose(any_free.q[0], q_b)
    multi = snap_multi_plan_check(checker, q_start, q_cands, ok, pruned)
    assert multi.reason.tolist() == [0, 3, 1, 2] and multi.solution.tolist() == [1, 0, -1, -1]
    assert multi.first_collision[1] > 0 and multi.first_collision[0] == -1
    # snap on the first candidate alone: blocked; the multi planners free it
    snap = snap_plan_check(checker, q_start, q_cands[:, 0], ok[:, 0], pruned)
    assert snap.reason.tolist() == [3, 3, 1, 2]
    # the same with collision=fast
    fast = FastCollisionChecker(model, checker.environment, exact=checker)
    assert ik_any_free_plan_check(fast, q_cands, ok, pruned).reason.tolist() == [0, 3, 1, 2]
    assert snap_multi_plan_check(fast, q_start, q_cands, ok, pruned).first_collision.tolist() == multi.first_collision.tolist()
    # a path blocked midway although both goals are free: ik_any_free reachable, snap_multi not
    middle = q_start + 0.5 * (q_a - q_start)
    mid_checker = RobotCollisionChecker(model, [_box_at(_hand(model, middle))])
    one = q_cands[:2, :1]
    assert ik_any_free_plan_check(mid_checker, one, ok[:2, :1], pruned[:2]).reason.tolist() == [0, 0]
    assert snap_multi_plan_check(mid_checker, q_start, one, ok[:2, :1], pruned[:2]).reason.tolist() == [3, 3]


def test_depth_snap_reads_only_depth_camera_and_robot(model):
    names = list(inspect.signature(depth_snap_plan_check).parameters)
    assert names[:4] == ["model", "depth", "camera", "q_start"]  # plus q, ik_ok and params: no meshes
    q_start = model.q_start.numpy()
    q_goal = (q_start + np.array([1.6, 0.3, 0.0, 0.3, 0.0, -0.2, 0.0])).astype(np.float32)  # the hand sweeps ~0.5 m
    n = int(waypoint_counts(q_start, q_goal[None], 0.05)[0])
    middle = q_start + 0.5 * (q_goal - q_start)
    hand_mid, hand_goal = _hand(model, middle), _hand(model, q_goal, "panda_hand")
    q = np.stack([q_goal, np.full(7, np.nan, np.float32)])
    ok = np.array([True, False])
    params = DepthSnapParams(thickness=0.03, voxel=0.005)
    camera = camera_looking_at(hand_mid)
    blocked = depth_snap_plan_check(model, wall_depth(camera, hand_mid), camera, q_start, q, ok, params)
    assert blocked.reason.tolist() == [3, 1] and 0 < blocked.first_collision[0] < n - 1
    empty = depth_snap_plan_check(model, np.zeros((48, 64), np.float32), camera, q_start, q, ok, params)
    assert empty.reason.tolist() == [0, 1]
    camera_goal = camera_looking_at(hand_goal)
    at_goal = depth_snap_plan_check(model, wall_depth(camera_goal, hand_goal), camera_goal, q_start, q, ok, params)
    assert at_goal.reason.tolist() == [2, 1]
    # the occupied shell behind the surface: a wall just beyond the hand's reach is free at thickness 0
    far = hand_mid + 0.25 * (camera.world_from_camera[:3, 3] - hand_mid) / np.linalg.norm(camera.world_from_camera[:3, 3] - hand_mid)
    assert depth_snap_plan_check(model, wall_depth(camera, far), camera, q_start, q, ok,
                                 DepthSnapParams(thickness=0.0)).reason.tolist() == [0, 1]


def test_label_noise():
    rng = np.random.default_rng(0)
    points = rng.random((2000, 3))
    smooth = points[:, 0] > 0.5
    salt = rng.random(2000) > 0.5
    assert label_noise(points, smooth) < 0.05
    assert label_noise(points, salt) > 0.3
    assert label_noise(points[:5], smooth[:5]) is None
