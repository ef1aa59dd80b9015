"""collision=fast: sphere coverage, distance-field bounds, and labels identical to the exact checker."""
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh

from components.collision.checker import RobotCollisionChecker
from components.collision.fast import FastCollisionChecker, FastParams
from components.collision.sdf import SceneDistanceField, SDFParams
from components.collision.spheres import coverage_slack, fit_link_spheres, link_fit_params
from components.planning import prune_gripper, snap_plan_check
from components.planning.snap import linear_waypoints, waypoint_counts
from components.robot.ik import IKParams, solve_ik
from components.robot.model import RobotModel, RobotSpec
from components.robot.presets import panda_config

sys.path.insert(0, str(Path(__file__).parents[1] / "planning"))
from scene import tabletop_scene, top_down_grasps  # noqa: E402


@pytest.fixture(scope="module")
def model():
    return RobotModel(RobotSpec.from_config(panda_config()))


@pytest.fixture(scope="module")
def free_fast(model):
    return FastCollisionChecker(model, [])


def _signed_distance(meshes, points):
    """Reference: min over meshes of the signed distance (negative inside a closed mesh), trimesh."""
    out = np.full(len(points), np.inf)
    for mesh in meshes:
        unsigned = np.abs(trimesh.proximity.signed_distance(mesh, points))
        inside = mesh.contains(points) if mesh.is_watertight else np.zeros(len(points), bool)
        out = np.minimum(out, np.where(inside, -unsigned, unsigned))
    return out


def test_spheres_cover_every_link_hull_and_mesh(model, free_fast):
    rng = np.random.default_rng(0)
    meshes = model.link_collision_meshes()
    params = free_fast.params
    for link, spheres in free_fast.spheres.items():
        hull = meshes[link].convex_hull
        # every mesh vertex, hull surface samples and interior points lie inside the union of spheres
        interior = trimesh.sample.volume_mesh(hull, 3000)
        points = np.concatenate([meshes[link].vertices, hull.sample(4000, seed=1), interior])
        assert (coverage_slack(points, spheres.centers, spheres.radii) >= 0).all(), link
        # and no sphere reaches more than the link's protrusion outside the hull
        protrusion, _ = link_fit_params(hull, params.protrusion, params.protrusion_fraction, params.sphere_spacing)
        normals, centres = hull.face_normals, hull.triangles_center
        depth = -((spheres.centers @ normals.T) - np.einsum("fi,fi->f", normals, centres)).max(axis=1)
        assert (spheres.radii - depth <= protrusion + 1e-5).all(), link
        # the level-0 bound holds every sphere
        assert (np.linalg.norm(spheres.centers - spheres.bound_center, axis=1) + spheres.radii <= spheres.bound_radius + 1e-9).all()
    # a fit is deterministic
    hull = meshes["panda_link3"].convex_hull
    a = fit_link_spheres(hull, 0.02, 0.004)
    assert np.array_equal(a.centers, fit_link_spheres(hull.copy(), 0.02, 0.004).centers)
    rng.random()


def test_points_on_links_match_fk(model, free_fast):
    q = model.random_configurations(64, seed=4)
    rot, trans = model.link_frames(q)
    ref = model.fk_stacked(q, model.collision_links)
    assert torch.allclose(rot, ref[..., :3, :3], atol=2e-6) and torch.allclose(trans, ref[..., :3, 3], atol=2e-6)


def test_sdf_is_a_lower_bound_with_the_right_sign():
    meshes = tabletop_scene()
    mug = trimesh.creation.annulus(r_min=0.03, r_max=0.04, height=0.08)  # non-convex, closed
    mug.apply_translation([0.7, -0.3, 0.04])
    meshes.append(mug)
    field = SceneDistanceField.from_meshes(meshes, SDFParams(spacing=0.01))
    rng = np.random.default_rng(3)
    lo, hi = np.array([0.1, -0.7, -0.2]), np.array([1.2, 0.7, 0.4])
    points = np.concatenate([lo + rng.random((2500, 3)) * (hi - lo),
                             np.concatenate([m.sample(300, seed=2) for m in meshes]) + rng.normal(0, 0.01, (300 * len(meshes), 3))])
    true = _signed_distance(meshes, points)
    bound = field.lower_bound(torch.as_tensor(points, dtype=torch.float32)).double().numpy()
    assert (bound <= true + 1e-6).all()  # never above the true signed distance
    assert (true[bound > 0] > 0).all()  # a positive bound is outside everything
    deep = true < -0.02
    assert deep.any() and (bound[deep] < 0).all()  # inside the table slab / a cylinder: negative
    near = (np.abs(true) < 0.05)
    # tight near the surfaces: within the lookup step, the sample spacing and the plane bound's corners
    assert np.median(true[near] - bound[near]) < 0.012


def _paths(model, n, seed, spread=1.0):
    """Straight paths from q_start to random in-limit goals (many fold into self-collision)."""
    q_start = model.q_start.numpy()
    rng = np.random.default_rng(seed)
    lo, hi = model.lower.numpy(), model.upper.numpy()
    goals = np.clip(q_start + spread * (rng.random((n, model.dof)) * (hi - lo) + lo - q_start), lo, hi).astype(np.float32)
    counts = waypoint_counts(q_start, goals, 0.05)
    return linear_waypoints(q_start, goals, counts)


@pytest.mark.parametrize("scene", ["tabletop", "sampled"])
def test_fast_labels_equal_exact(model, scene):
    if scene == "tabletop":
        meshes = tabletop_scene()
        poses = top_down_grasps(200, seed=5)
    else:
        from components.corpus import Corpus
        from components.world import sample_scene, scene_seed
        from pipeline.schema import compose_config

        cfg = compose_config(["store.root=/tmp/unused"])
        geometry = sample_scene(cfg["environment"], Corpus.from_config(cfg["corpus"]), 3, "train", scene_seed(0, "train", 1))
        meshes = [geometry.obstacle_mesh()] + geometry.object_meshes_world()
        # grasp-like poses: straight down onto the objects' tops, random yaw, some sunk into them
        rng = np.random.default_rng(7)
        poses = top_down_grasps(200, seed=6)
        tops = np.array([m.bounds[1] for m in meshes[1:]])
        pick = rng.integers(0, len(tops), 200)
        poses[:, :3, 3] = tops[pick] * [1, 1, 1] + rng.normal(0, 0.03, (200, 3))
    exact = RobotCollisionChecker(model, meshes)
    fast = FastCollisionChecker(model, meshes, FastParams(), exact=exact)
    pruned_exact, pruned_fast = prune_gripper(exact, poses), prune_gripper(fast, poses)
    sphered = FastCollisionChecker(model, meshes, FastParams(prune_broad_phase=1), exact=exact)
    assert (prune_gripper(sphered, poses) == pruned_exact).all()
    assert (pruned_exact == pruned_fast).all() and 0 < pruned_exact.sum() < len(poses)
    ik = solve_ik(model, poses, IKParams())
    a = snap_plan_check(exact, model.q_start.numpy(), ik.q, ik.ok, pruned_exact)
    b = snap_plan_check(fast, model.q_start.numpy(), ik.q, ik.ok, pruned_fast)
    assert (a.reason == b.reason).all() and (a.reachable == b.reachable).all()
    assert (a.first_collision == b.first_collision).all()
    # random long paths: environment and self-collision, first waypoints identical
    waypoints, path_index = _paths(model, 150, seed=8)
    first_exact = exact.first_collisions(waypoints, path_index, 150)
    first_fast = fast.first_collisions(waypoints, path_index, 150)
    assert (first_exact == first_fast).all() and (first_exact >= 0).sum() > 20
    assert fast.stats.exact_rows < fast.stats.broad_phase_rows  # the broad phase cleared something


def test_self_collision_equal_exact(model, free_fast):
    exact = free_fast.exact
    q = model.random_configurations(600, seed=21).numpy()
    expected = exact.in_self_collision(q)
    assert 0 < expected.sum() < len(q)
    assert (free_fast.in_collision(q) == expected).all()
    waypoints, path_index = _paths(model, 120, seed=9)
    assert (free_fast.first_collisions(waypoints, path_index, 120) == exact.first_collisions(waypoints, path_index, 120)).all()


def test_params_are_checked():
    assert FastParams.from_dict({"name": "fast", "sdf_spacing": "0.02"}).sdf_spacing == 0.02
    with pytest.raises(ValueError, match="unknown keys"):
        FastParams.from_dict({"spacing": 1})
    with pytest.raises(ValueError):
        FastParams.from_dict({"sdf_spacing": 0})
