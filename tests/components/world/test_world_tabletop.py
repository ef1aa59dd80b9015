import copy

import fcl
import numpy as np
import pytest

from components.corpus import Corpus
from components.world.environment import make_environment
from components.world.placement import PlacedObject, Rect, Workspace, place_upright
from components.world.scene import SceneGeometry
from components.world.tabletop import box_arrays, sample_scene, scene_seed

CORPUS_CFG = {"name": "mugs_bowls", "classes": ["mug", "bowl"], "instances_per_class": 50, "test_fraction": 0.2,
              "seed": 0}
ENV = {"name": "tabletop",
       "table": {"x_range": [0.25, 1.05], "y_range": [-0.5, 0.5], "top_z": 0.0, "thickness": 0.05},
       "placement": {"x_range": [0.3, 0.8], "y_range": [-0.3, 0.3]},
       "workspace": {"center": [0.0, 0.0, 0.333], "radius": 0.8},
       "max_attempts": 200}


@pytest.fixture(scope="module")
def corpus():
    return Corpus.from_config(CORPUS_CFG)


def env_with(**changes):
    cfg = copy.deepcopy(ENV)
    for dotted, value in changes.items():
        node, *path = dotted.split("__")
        if path:
            cfg[node][path[0]] = value
        else:
            cfg[node] = value
    return cfg


def _fcl_world(mesh):
    """An fcl object built from the world-frame mesh (independent of the sampler's own transforms)."""
    bvh = fcl.BVHModel()
    bvh.beginModel(len(mesh.vertices), len(mesh.faces))
    bvh.addSubModel(np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64))
    bvh.endModel()
    return fcl.CollisionObject(bvh, fcl.Transform())


def check_scene(scene: SceneGeometry, env: dict, corpus, n: int, split: str, clearance: float = 0.005):
    table, workspace = env["table"], env["workspace"]
    top_z = table["top_z"]
    assert scene.environment == "tabletop" and len(scene.objects) == n
    assert scene.obstacle_vertices.dtype == np.float32 and scene.obstacle_faces.dtype == np.int32
    obstacle = scene.obstacle_mesh()
    assert obstacle.is_watertight and obstacle.is_volume
    np.testing.assert_allclose(obstacle.bounds, [[table["x_range"][0], table["y_range"][0], top_z - table["thickness"]],
                                                 [table["x_range"][1], table["y_range"][1], top_z]], atol=1e-6)
    split_ids = {i.id for i in corpus.instances(split)}
    meshes = scene.object_meshes_world()
    for obj, mesh in zip(scene.objects, meshes):
        assert obj.split == split and obj.id in split_ids and obj.cls == obj.id.rsplit("_", 1)[0]
        assert obj.vertices.dtype == np.float32 and obj.faces.dtype == np.int32
        pose = obj.world_from_object
        assert pose.dtype == np.float64 and pose.shape == (4, 4)
        # Upright: a pure yaw (z axis kept), a proper rotation, bottom on the table top.
        np.testing.assert_allclose(pose[:3, :3] @ pose[:3, :3].T, np.eye(3), atol=1e-12)
        np.testing.assert_array_equal(pose[2, :3], [0.0, 0.0, 1.0])
        assert np.linalg.det(pose[:3, :3]) == pytest.approx(1.0)
        world = np.asarray(mesh.vertices)
        assert abs(world[:, 2].min() - top_z) <= 1e-6  # neither penetrating nor floating
        assert Rect(tuple(table["x_range"]), tuple(table["y_range"])).contains_points(world[:, :2])
        placement = env["placement"]
        assert placement["x_range"][0] <= pose[0, 3] <= placement["x_range"][1]
        assert placement["y_range"][0] <= pose[1, 3] <= placement["y_range"][1]
        distance_to_center = np.linalg.norm(world - np.asarray(workspace["center"]), axis=1)
        assert distance_to_center.min() <= workspace["radius"]
    fcl_objects = [_fcl_world(m) for m in meshes]
    for i in range(n):
        for j in range(i + 1, n):
            assert fcl.collide(fcl_objects[i], fcl_objects[j], fcl.CollisionRequest(), fcl.CollisionResult()) == 0
            gap = fcl.distance(fcl_objects[i], fcl_objects[j], fcl.DistanceRequest(), fcl.DistanceResult())
            assert gap >= clearance - 1e-6, (i, j, gap)
            # Volumetric check too (fcl only sees surfaces): no object's vertices lie inside another.
            assert not meshes[j].contains(meshes[i].vertices[::7]).any()
            assert not meshes[i].contains(meshes[j].vertices[::7]).any()


@pytest.mark.parametrize("n, split, seed", [(1, "train", 0), (3, "train", 1), (3, "test", 2), (8, "train", 3),
                                            (10, "test", 4)])
def test_scene_placement_is_valid(corpus, n, split, seed):
    scene = sample_scene(ENV, corpus, n, split, seed)
    check_scene(scene, ENV, corpus, n, split)


def test_objects_rest_on_a_raised_table_with_a_wider_clearance(corpus):
    env = env_with(table__top_z=0.72, clearance=0.02)
    for seed in range(3):
        check_scene(sample_scene(env, corpus, 4, "train", seed), env, corpus, 4, "train", clearance=0.02)


def test_every_object_reaches_into_a_small_workspace(corpus):
    env = env_with(workspace={"center": [0.3, 0.0, 0.0], "radius": 0.12})
    for seed in range(3):
        check_scene(sample_scene(env, corpus, 2, "test", seed), env, corpus, 2, "test")


def test_sample_scene_is_deterministic(corpus):
    a = sample_scene(ENV, corpus, 5, "train", 11)
    b = sample_scene(ENV, Corpus.from_config(CORPUS_CFG), 5, "train", 11)
    assert [o.id for o in a.objects] == [o.id for o in b.objects]
    for oa, ob in zip(a.objects, b.objects):
        np.testing.assert_array_equal(oa.world_from_object, ob.world_from_object)
        np.testing.assert_array_equal(oa.vertices, ob.vertices)
        np.testing.assert_array_equal(oa.faces, ob.faces)
    np.testing.assert_array_equal(a.obstacle_vertices, b.obstacle_vertices)
    np.testing.assert_array_equal(a.obstacle_faces, b.obstacle_faces)
    c = sample_scene(ENV, corpus, 5, "train", 12)
    assert not all(np.array_equal(oa.world_from_object, oc.world_from_object) for oa, oc in zip(a.objects, c.objects))


@pytest.mark.parametrize("n_objects", [0, -1, 2.5, True])
def test_bad_object_count_names_the_key(corpus, n_objects):
    with pytest.raises(ValueError, match="scene.n_objects"):
        sample_scene(ENV, corpus, n_objects, "train", 0)


def test_impossible_placement_fails_clearly(corpus):
    env = env_with(placement={"x_range": [0.5, 0.52], "y_range": [0.0, 0.02]}, max_attempts=50)
    with pytest.raises(RuntimeError, match=r"tabletop.*scene.n_objects=60"):
        sample_scene(env, corpus, 60, "train", 0)


@pytest.mark.parametrize("cfg, key", [
    ({**ENV, "name": "kitchen"}, "environment.name"),
    (env_with(placement={"x_range": [0.1, 0.8], "y_range": [-0.3, 0.3]}), "environment.placement"),
    (env_with(placement={"x_range": [0.8, 0.3], "y_range": [-0.3, 0.3]}), "environment.placement.x_range"),
    (env_with(table__thickness=0.0), "environment.table.thickness"),
    (env_with(workspace={"center": [0, 0], "radius": 0.8}), "environment.workspace.center"),
    (env_with(workspace={"center": [0, 0, 0], "radius": -1}), "environment.workspace.radius"),
    (env_with(max_attempts=0), "environment.max_attempts"),
    (env_with(clearance=-0.01), "environment.clearance"),
])
def test_bad_environment_config_names_the_key(corpus, cfg, key):
    with pytest.raises(ValueError, match=key):
        sample_scene(cfg, corpus, 1, "train", 0)


def test_bad_split_is_refused(corpus):
    with pytest.raises(ValueError, match="split"):
        sample_scene(ENV, corpus, 1, "validation", 0)


def test_environment_registry_builds_tabletop():
    env = make_environment(ENV)
    vertices, faces = env.obstacle_arrays()
    assert env.name == "tabletop" and vertices[:, 2].max() == np.float32(ENV["table"]["top_z"])


def test_scene_seed_is_stable_and_distinct():
    assert scene_seed(0, "train", 3) == 4250358894493556408  # pinned: sha256, not the salted hash()
    seeds = {scene_seed(s, split, i) for s in range(3) for split in ("train", "test") for i in range(50)}
    assert len(seeds) == 300 and all(0 <= s < 2 ** 63 for s in seeds)
    with pytest.raises(ValueError, match="split"):
        scene_seed(0, "val", 0)


def test_placement_keeps_clear_of_an_obstacle(corpus):
    """place_upright with an obstacle (what a box environment's walls will use)."""
    wall_vertices, wall_faces = box_arrays((0.45, 0.55), (-0.3, 0.3), (0.0, 0.2))
    wall = fcl.CollisionObject(_make_bvh(wall_vertices, wall_faces), fcl.Transform())
    objects = [PlacedObject(*corpus.mesh_arrays(i)) for i in corpus.sample("train", 4, np.random.default_rng(0))]
    place_upright(objects, support_z=0.0, sample_region=Rect((0.3, 0.7), (-0.25, 0.25)),
                  footprint_region=Rect((0.25, 1.05), (-0.5, 0.5)), workspace=Workspace((0.0, 0.0, 0.333), 0.8),
                  clearance=0.01, max_attempts=500, rng=np.random.default_rng(1), obstacle=wall)
    for obj in objects:
        pose = obj.world_from_object
        world = obj.vertices.astype(np.float64) @ pose[:3, :3].T + pose[:3, 3]
        placed = fcl.CollisionObject(_make_bvh(world, obj.faces), fcl.Transform())
        assert fcl.distance(placed, wall, fcl.DistanceRequest(), fcl.DistanceResult()) >= 0.01 - 1e-6
        # The wall spans the sampled y range, so every object ends up wholly on one side of it.
        assert world[:, 0].max() < 0.45 or world[:, 0].min() > 0.55


def _make_bvh(vertices, faces):
    bvh = fcl.BVHModel()
    bvh.beginModel(len(vertices), len(faces))
    bvh.addSubModel(np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64))
    bvh.endModel()
    return bvh


def test_placement_builds_fcl_models_only_for_pairs_whose_discs_meet(corpus):
    """The narrow phase (and each mesh's BVH) runs only where bounding discs overlap or an obstacle is near: a
    lone object builds none; crowded ones do, and keep their clearance as measured by FCL on meshes built apart."""
    (lone,) = [PlacedObject(*corpus.mesh_arrays(i)) for i in corpus.sample("train", 1, np.random.default_rng(0))]
    place_upright([lone], support_z=0.0, sample_region=Rect((0.3, 0.5), (-0.1, 0.1)),
                  footprint_region=Rect((0.0, 1.0), (-0.5, 0.5)), workspace=Workspace((0.4, 0.0, 0.0), 1.0),
                  clearance=0.01, max_attempts=10, rng=np.random.default_rng(1))
    assert lone.world_from_object is not None and lone._bvh is None
    crowded = [PlacedObject(*corpus.mesh_arrays(i)) for i in corpus.sample("train", 4, np.random.default_rng(0))]
    place_upright(crowded, support_z=0.0, sample_region=Rect((0.3, 0.5), (-0.1, 0.1)),
                  footprint_region=Rect((0.0, 1.0), (-0.5, 0.5)), workspace=Workspace((0.4, 0.0, 0.0), 1.0),
                  clearance=0.01, max_attempts=2000, rng=np.random.default_rng(1))
    assert any(obj._bvh is not None for obj in crowded)
    worlds = []
    for obj in crowded:
        pose = obj.world_from_object
        worlds.append(fcl.CollisionObject(_make_bvh(obj.vertices.astype(np.float64) @ pose[:3, :3].T + pose[:3, 3],
                                                    obj.faces), fcl.Transform()))
    for i in range(len(worlds)):
        for j in range(i):
            assert fcl.distance(worlds[i], worlds[j], fcl.DistanceRequest(), fcl.DistanceResult()) >= 0.01 - 1e-6


def test_a_scaled_camera_splits_each_pixel_into_a_block_with_the_same_centre():
    from components.world.camera import Camera

    camera = Camera.from_fov(160, 120, 45.0, eye=(1.0, 0.0, 1.0), target=(0.0, 0.0, 0.5))
    fine = camera.scaled(4)
    assert (fine.width, fine.height) == (640, 480)
    np.testing.assert_array_equal(fine.world_from_camera, camera.world_from_camera)
    rays, fine_rays = camera.pixel_rays(), fine.pixel_rays()  # z = 1: the means of a block's rays is its centre
    blocks = fine_rays.reshape(120, 4, 160, 4, 3).mean(axis=(1, 3))
    np.testing.assert_allclose(blocks, rays, atol=1e-12)
