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


@pytest.fixture(scope="module")
def tabletop(model):
    """(exact checker, fast checker, IK of 120 top-down grasps, pruned) on the tabletop scene."""
    meshes = tabletop_scene()
    exact = RobotCollisionChecker(model, meshes)
    checker = FastCollisionChecker(model, meshes, exact=exact)
    poses = top_down_grasps(120, seed=2)
    return exact, checker, solve_ik(model, poses, IKParams()), prune_gripper(checker, poses)


def test_what_is_proven_holds_under_a_dense_check(model, tabletop):
    exact, checker, ik, pruned = tabletop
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


def _relative_hull(checker, certifier, q, pair):
    """[n, V, 3] the pair's distal hull in its proximal link's frame at configurations q [n, dof]."""
    a, b = certifier._proximal[pair], certifier._distal[pair]
    poses = checker.link_poses(torch.as_tensor(q, dtype=torch.float32))  # [n, L, 4, 4]
    rel = np.linalg.inv(poses[:, a]) @ poses[:, b]
    v = np.asarray(checker.geometry[b].hull.vertices)
    return v @ rel[:, :3, :3].transpose(0, 2, 1) + rel[:, None, :3, 3]


def test_pair_and_link_motion_bounds_hold_for_sampled_segments(model):
    """The motion bound of _motion (the linear one or the chord: the hull-vertex displacement between the
    ends plus the curve term) covers every point of every segment, for links against the environment and
    for self pairs (relative motion)."""
    checker = RobotCollisionChecker(model, [trimesh.creation.box((0.1, 0.1, 0.1))])
    certifier = SegmentCertifier(checker)
    rng = np.random.default_rng(1)
    q0 = model.random_configurations(60, 2).numpy().astype(np.float64)
    q1 = q0 + rng.uniform(-0.15, 0.15, q0.shape)
    R = certifier.R.double().numpy()
    n_links, n_pairs = len(checker.links), len(certifier.pair_a)
    frames = lambda q: model.link_frames(torch.as_tensor(q, dtype=torch.float32))  # noqa: E731
    for kind, count in ((0, n_links), (1, n_pairs)):
        for entity in range(count):
            kinds, entities = np.full(len(q0), kind), np.full(len(q0), entity)
            rows = np.arange(len(q0))
            with torch.no_grad():
                p0 = certifier._item_poses(*frames(q0), rows, kinds, entities)
                p1 = certifier._item_poses(*frames(q1), rows, kinds, entities)
            bound = certifier._motion(q0, q1, R, kinds, entities, p0, p1)
            for t in np.linspace(0, 1, 7):
                qt = q0 + t * (q1 - q0)
                # the proof needs disp(q0 -> qt) + disp(qt -> q1) <= the bound at every t (the distance at qt
                # is >= c0 - the first, >= c1 - the second)
                total = _displacement(checker, certifier, kind, entity, q0, qt) \
                    + _displacement(checker, certifier, kind, entity, qt, q1)
                assert (total <= bound + 1e-5).all(), (kind, entity)


def _displacement(checker, certifier, kind, entity, qa, qb):
    """[n] the largest displacement of a hull point between configurations qa and qb [n, dof]: a link in the
    world, a pair's distal link in its proximal link's frame."""
    if kind == 1:
        return np.linalg.norm(_relative_hull(checker, certifier, qb, entity) - _relative_hull(checker, certifier, qa, entity),
                              axis=2).max(axis=1)
    pa, pb = (checker.link_poses(torch.as_tensor(x, dtype=torch.float32))[:, entity] for x in (qa, qb))
    v = np.asarray(checker.geometry[entity].hull.vertices)
    moved = (v @ pb[:, :3, :3].transpose(0, 2, 1) + pb[:, None, :3, 3]) - (v @ pa[:, :3, :3].transpose(0, 2, 1) + pa[:, None, :3, 3])
    return np.linalg.norm(moved, axis=2).max(axis=1)


def test_a_transferred_bound_is_below_the_exact_distance(model):
    """d(w) >= d(a) - chord(a, w): an anchor's exact distance carried to another configuration by the largest
    hull-vertex displacement between the two never exceeds the exact distance there (links and pairs)."""
    meshes = tabletop_scene()
    checker = RobotCollisionChecker(model, meshes)
    certifier = SegmentCertifier(checker)
    rng = np.random.default_rng(2)
    qa = model.random_configurations(40, 3).numpy().astype(np.float64)
    qw = qa + rng.uniform(-0.3, 0.3, qa.shape)
    rows = np.arange(len(qa))
    for kind, entities in ((0, [checker.links.index("panda_hand"), checker.links.index("panda_leftfinger")]),
                           (1, list(range(len(certifier.pair_a))))):
        for entity in entities:
            kinds, ents = np.full(len(qa), kind), np.full(len(qa), entity)
            da, ta = certifier._exact_bound(qa, kinds, ents)
            dw, tw = certifier._exact_bound(qw, kinds, ents)
            with torch.no_grad():
                pa = certifier._item_poses(*model.link_frames(torch.as_tensor(qa, dtype=torch.float32)), rows, kinds, ents)
                pw = certifier._item_poses(*model.link_frames(torch.as_tensor(qw, dtype=torch.float32)), rows, kinds, ents)
            chord = certifier._chord(kinds, ents, pa, pw)
            ok = ~ta & ~tw
            assert ok.sum() >= 10
            assert (da[ok] - chord[ok] <= dw[ok] + 1e-5).all(), (kind, entity)


def test_anchor_transfer_gives_the_same_proof_with_fewer_exact_distances(model, tabletop):
    """transfer_rounds=0 (every unproven segment's ends computed exactly) and the default give the same codes
    and first segments on a tabletop scene; the anchors need fewer exact distances."""
    from components.collision.continuous import ContinuousParams

    _, checker, ik, pruned = tabletop
    q_start = model.q_start.numpy()
    goals = ik.q[ik.ok & ~pruned]
    waypoints, path_index = linear_waypoints(q_start, goals, waypoint_counts(q_start, goals, 0.05))
    free = np.nonzero(checker.first_collisions(waypoints, path_index, len(goals)) < 0)[0]  # free at the waypoints
    keep = np.isin(path_index, free)
    renumber = np.full(len(goals), -1)
    renumber[free] = np.arange(free.size)
    waypoints, path_index = waypoints[keep], renumber[path_index[keep]]
    results = [SegmentCertifier(checker, ContinuousParams(transfer_rounds=r)).certify(waypoints, path_index, len(free))
               for r in (0, 4)]
    assert results[0].code.tolist() == results[1].code.tolist()
    assert results[0].first_segment.tolist() == results[1].first_segment.tolist()
    assert (results[0].code == PROVEN).sum() >= 10
    assert results[1].n_exact_distances < results[0].n_exact_distances


def test_the_first_touching_waypoint_is_found_with_anchors(model):
    """certify called on a path that touches at two waypoints (2 and 6 of 9): the first segment reported is the
    first touching one with anchors as without them (an anchor may land on the later one first)."""
    from components.collision.continuous import ContinuousParams

    q_start = model.q_start.numpy()
    waypoints = np.linspace(q_start, q_start + np.array([1.8, 0, 0, 0, 0, 0, 0], np.float32), 9).astype(np.float32)
    cubes = []
    for k in (2, 6):
        cube = trimesh.creation.box((0.01, 0.01, 0.01))
        cube.apply_translation(model.fk_links(torch.as_tensor(waypoints[k])[None])["panda_link7"][0, :3, 3].double().numpy())
        cubes.append(cube)
    exact = RobotCollisionChecker(model, cubes)
    assert exact.path_first_collision(waypoints) == 2
    for rounds in (0, 4):
        proof = SegmentCertifier(exact, ContinuousParams(transfer_rounds=rounds)).certify(
            waypoints, np.zeros(len(waypoints), np.int64), 1)
        assert proof.code.tolist() == [BETWEEN_WAYPOINTS] and proof.first_segment.tolist() == [2], rounds
