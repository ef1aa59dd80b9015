"""Link hull distances that the proofs may use as lower bounds."""
import fcl
import numpy as np
import pytest
import torch
import trimesh

from components.collision.checker import RobotCollisionChecker
from components.collision.geometry import LinkGeometry, fcl_bvh, fcl_transform, hull_pair_distances
from components.robot.model import RobotModel, RobotSpec
from components.robot.presets import panda_config


@pytest.fixture(scope="module")
def model():
    return RobotModel(RobotSpec.from_config(panda_config()))


def _surface_distance(a, b, pose_a, pose_b, certify: bool = True) -> float:
    """Fresh triangle BVHs of two hulls: the least distance between points of their surfaces that FCL found
    (so never below the true distance of two separated hulls), checked to be no more than 1e-6 m above the
    hulls' support gap along its own witness direction (a lower bound): so it is the distance, to 1e-6 m
    (certify=False: one hull inside the other, whose surfaces' distance is not the solids')."""
    oa = fcl.CollisionObject(fcl_bvh(a.hull), fcl_transform(pose_a))
    ob = fcl.CollisionObject(fcl_bvh(b.hull), fcl_transform(pose_b))
    result = fcl.DistanceResult()
    distance = fcl.distance(oa, ob, fcl.DistanceRequest(enable_nearest_points=True), result)
    if certify and distance > 1e-3:
        p, q = (np.asarray(x, dtype=np.float64) for x in result.nearest_points)
        n = (q - p) / np.linalg.norm(q - p)
        va = np.asarray(a.hull.vertices) @ pose_a[:3, :3].T + pose_a[:3, 3]
        vb = np.asarray(b.hull.vertices) @ pose_b[:3, :3].T + pose_b[:3, 3]
        assert (vb @ n).min() - (va @ n).max() >= distance - 1e-6
    return distance


def test_hull_pair_distances_are_tight_lower_bounds_of_the_panda_self_pairs(model):
    """At random configurations, every checked self pair: never above the hulls' surface distance (GJK's own
    Convex distance is, by up to centimetres: benchmarks/fcl_distance_accuracy.py), and within the trusted
    share of it (WITNESS_TRUST_SHARE: 1%)."""
    checker = RobotCollisionChecker(model, [])
    rng = np.random.default_rng(3)
    lower, upper = model.lower.double().numpy(), model.upper.double().numpy()
    q = lower + rng.random((40, model.dof)) * (upper - lower)
    with torch.no_grad():
        poses = checker.link_poses(torch.as_tensor(q, dtype=model.dtype))
    a, b = (np.array(x) for x in zip(*checker.self_pair_ids))
    bounds, surfaces = [], []
    for pose in poses:
        bounds.append(hull_pair_distances(checker.geometry, a, b, pose[a], pose[b]))
        surfaces += [_surface_distance(checker.geometry[i], checker.geometry[j], pose[i], pose[j]) for i, j in zip(a, b)]
    bounds, surfaces = np.concatenate(bounds), np.array(surfaces)
    apart = surfaces > 1e-3
    assert apart.sum() > 0.9 * len(surfaces)
    assert (bounds[apart] <= surfaces[apart] + 1e-6).all()
    assert (bounds[apart] >= 0.98 * surfaces[apart] - 1e-6).all()


def test_hull_pair_distances_see_a_hull_inside_another():
    """A small box inside a large one: their surfaces are apart, the solids are not."""
    geometry = [LinkGeometry.from_mesh("big", trimesh.creation.box((0.2, 0.2, 0.2))),
                LinkGeometry.from_mesh("small", trimesh.creation.box((0.02, 0.02, 0.02)))]
    inside, outside = np.eye(4), np.eye(4)
    outside[:3, 3] = (0.3, 0.0, 0.0)
    assert _surface_distance(geometry[0], geometry[1], np.eye(4), inside, certify=False) > 0.05
    bounds = hull_pair_distances(geometry, np.array([0, 0]), np.array([1, 1]), np.stack([np.eye(4)] * 2),
                                 np.stack([inside, outside]))
    assert bounds[0] <= 0
    assert bounds[1] == pytest.approx(0.3 - 0.1 - 0.01, abs=1e-6)
