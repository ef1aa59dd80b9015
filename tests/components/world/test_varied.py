"""varied_tabletop: a per-scene table pose and distractor obstacles (components/world/varied.py)."""
import copy
import subprocess
import sys
from pathlib import Path

import fcl
import numpy as np
import pytest
from omegaconf import OmegaConf

from components.corpus import Corpus
from components.geometry import invert_transform
from components.world.environment import make_environment
from components.world.placement import Rect
from components.world.tabletop import sample_scene, scene_seed

ROOT = Path(__file__).resolve().parents[3]
ENV = {k: v for k, v in OmegaConf.to_container(OmegaConf.load(ROOT / "conf" / "environment" / "varied_tabletop.yaml")).items()
       if k != "defaults"}  # the option's schema (pipeline/schema.py) is no environment setting
CORPUS_CFG = {"name": "mugs_bowls", "classes": ["mug", "bowl"], "instances_per_class": 50, "test_fraction": 0.2,
              "seed": 0}
SEEDS = [scene_seed(0, "train", i) for i in range(4)]


@pytest.fixture(scope="module")
def corpus():
    return Corpus.from_config(CORPUS_CFG)


@pytest.fixture(scope="module")
def scenes(corpus):
    return [sample_scene(ENV, corpus, 3, "train", seed) for seed in SEEDS]


def env_with(**changes):
    """ENV with `a__b=value` set at environment.a.b."""
    cfg = copy.deepcopy(ENV)
    for dotted, value in changes.items():
        *path, last = dotted.split("__")
        node = cfg
        for name in path:
            node = node[name]
        node[last] = value
    return cfg


def table_pose(seed):
    """(near_x, top_z, yaw) as the environment draws them: the first three draws of the scene's rng."""
    rng = np.random.default_rng(seed)
    t = ENV["table"]
    return rng.uniform(*t["near_x_range"]), rng.uniform(*t["top_z_range"]), np.deg2rad(rng.uniform(*t["yaw_deg_range"]))


def table_from_world(near_x, top_z, yaw):
    world_from_table = np.eye(4)
    c, s = np.cos(yaw), np.sin(yaw)
    world_from_table[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    world_from_table[:3, 3] = (near_x, 0.0, top_z)
    return invert_transform(world_from_table)


def _fcl(mesh):
    bvh = fcl.BVHModel()
    bvh.beginModel(len(mesh.vertices), len(mesh.faces))
    bvh.addSubModel(np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64))
    bvh.endModel()
    return fcl.CollisionObject(bvh, fcl.Transform())


def test_same_seed_same_bytes(corpus, scenes):
    again = sample_scene(ENV, corpus, 3, "train", SEEDS[0])
    first = scenes[0]
    for name in ("obstacle_vertices", "obstacle_faces", "reference_obstacle_vertices", "reference_obstacle_faces"):
        assert getattr(again, name).tobytes() == getattr(first, name).tobytes(), name
    assert [o.id for o in again.objects] == [o.id for o in first.objects]
    for a, b in zip(again.objects, first.objects):
        assert a.world_from_object.tobytes() == b.world_from_object.tobytes()


def test_table_varies_across_seeds(scenes):
    poses = np.array([table_pose(seed) for seed in SEEDS])
    assert np.ptp(poses[:, 0]) > 0.02 and np.ptp(poses[:, 1]) > 0.05 and np.ptp(poses[:, 2]) > np.deg2rad(5)
    tops = [scene.objects[0].world_from_object[2, 3] for scene in scenes]
    np.testing.assert_allclose(tops, poses[:, 1], atol=1e-12)
    assert len({scene.obstacle_vertices.tobytes() for scene in scenes}) == len(scenes)


def test_objects_stand_on_the_top_inside_it(corpus, scenes):
    t = ENV["table"]
    top = Rect((0.0, t["depth"]), (-t["width"] / 2, t["width"] / 2))
    placement = Rect(tuple(ENV["placement"]["x_range"]), tuple(ENV["placement"]["y_range"]))
    split_ids = {i.id for i in corpus.instances("train")}
    for seed, scene in zip(SEEDS, scenes):
        to_table = table_from_world(*table_pose(seed))
        assert len(scene.objects) == 3 and all(o.id in split_ids for o in scene.objects)
        for obj, mesh in zip(scene.objects, scene.object_meshes_world()):
            np.testing.assert_array_equal(obj.world_from_object[2, :3], [0.0, 0.0, 1.0])  # upright
            local = np.asarray(mesh.vertices) @ to_table[:3, :3].T + to_table[:3, 3]
            assert abs(local[:, 2].min()) <= 1e-6  # bottom exactly on the top
            assert top.contains_points(local[:, :2])
            origin = to_table[:3, :3] @ obj.world_from_object[:3, 3] + to_table[:3, 3]
            assert placement.contains_points(origin[None, :2] + np.array([[0.0, 0.0]]))
            center = np.asarray(ENV["workspace"]["center"])
            assert np.linalg.norm(np.asarray(mesh.vertices) - center, axis=1).min() <= ENV["workspace"]["radius"]


def test_distractors_are_obstacles_not_targets(corpus, scenes):
    t = ENV["table"]
    table_volume = t["depth"] * t["width"] * t["thickness"]
    for seed, scene in zip(SEEDS, scenes):
        obstacle = scene.obstacle_mesh()
        assert obstacle.is_watertight and obstacle.is_volume
        assert obstacle.volume > table_volume + 1e-5  # at least one distractor (count_range starts at 1)
        # Distractors stand on the top and stay below max_top_z; their tops are above the targets' bottoms.
        assert obstacle.bounds[1, 2] <= ENV["obstacles"]["max_top_z"] + 1e-6
        assert obstacle.bounds[1, 2] >= table_pose(seed)[1] + ENV["obstacles"]["height_range"][0] - 1e-3
        # Lifted 2 mm off the table, a target touches nothing: no distractor intersects it.
        world = _fcl(obstacle)
        for mesh in scene.object_meshes_world():
            lifted = mesh.copy()
            lifted.apply_translation((0.0, 0.0, 0.002))
            assert fcl.collide(_fcl(lifted), world, fcl.CollisionRequest(), fcl.CollisionResult()) == 0


def test_without_distractors_the_same_table_and_targets(corpus, scenes):
    """count_range [0, 0] keeps the rng stream: the same tables and targets, the table alone as obstacle."""
    bare = sample_scene(env_with(obstacles__count_range=[0, 0]), corpus, 3, "train", SEEDS[1])
    full = scenes[1]
    assert [o.id for o in bare.objects] == [o.id for o in full.objects]
    for a, b in zip(bare.objects, full.objects):
        np.testing.assert_array_equal(a.world_from_object, b.world_from_object)
    assert len(bare.obstacle_vertices) == 8
    t = ENV["table"]
    assert bare.obstacle_mesh().volume == pytest.approx(t["depth"] * t["width"] * t["thickness"], rel=1e-5)


def test_reference_is_the_nominal_table(scenes):
    t = ENV["table"]
    near_x, top_z = np.mean(t["near_x_range"]), np.mean(t["top_z_range"])
    assert np.mean(t["yaw_deg_range"]) == 0.0  # the bounds below assume the nominal yaw is 0
    for scene in scenes:
        reference = scene.reference_obstacle_mesh()
        assert len(reference.vertices) == 8 and reference.is_watertight
        np.testing.assert_allclose(reference.bounds, [[near_x, -t["width"] / 2, top_z - t["thickness"]],
                                                      [near_x + t["depth"], t["width"] / 2, top_z]], atol=1e-6)
        assert scene.reference_obstacle_vertices.tobytes() == scenes[0].reference_obstacle_vertices.tobytes()
    assert make_environment(ENV).obstacle_arrays()[0].tobytes() == scenes[0].reference_obstacle_vertices.tobytes()


def test_tabletop_reference_falls_back_to_its_obstacle(corpus):
    env = OmegaConf.to_container(OmegaConf.load(ROOT / "conf" / "environment" / "tabletop.yaml"))
    env.pop("defaults", None)
    scene = sample_scene(env, corpus, 2, "train", SEEDS[0])
    assert scene.reference_obstacle_vertices is None and scene.reference_obstacle_faces is None
    np.testing.assert_array_equal(scene.reference_obstacle_mesh().vertices, scene.obstacle_mesh().vertices)


def test_targets_in_the_head_camera_view(scenes):
    from pipeline.stages import camera_from_config

    camera_cfg = OmegaConf.to_container(OmegaConf.load(ROOT / "conf" / "camera" / "head.yaml"))
    camera = camera_from_config(camera_cfg)
    camera_from_world = invert_transform(camera.world_from_camera)
    for scene in scenes:
        for mesh in scene.object_meshes_world():
            p = np.asarray(mesh.vertices) @ camera_from_world[:3, :3].T + camera_from_world[:3, 3]
            u, v = camera.fx * p[:, 0] / p[:, 2] + camera.cx, camera.fy * p[:, 1] / p[:, 2] + camera.cy
            assert (p[:, 2] > 0).all() and (0 <= u).all() and (u <= camera.width).all()
            assert (0 <= v).all() and (v <= camera.height).all()


@pytest.mark.parametrize("changes, key, shown", [
    ({"table__near_x_range": [0.4, 0.2]}, "environment.table.near_x_range", "[0.4, 0.2]"),
    ({"table__top_z_range": "high"}, "environment.table.top_z_range", "'high'"),
    ({"table__yaw_deg_range": [10, -10]}, "environment.table.yaw_deg_range", "[10, -10]"),
    ({"table__depth": "deep"}, "environment.table.depth", "'deep'"),
    ({"table__thickness": 0}, "environment.table.thickness", "0"),
    ({"placement__x_range": [0.06, 0.95]}, "environment.placement", "0.95"),
    ({"table__width": 0.4}, "environment.placement", "environment.table.width=0.4"),
    ({"obstacles__count_range": [-1, 2]}, "environment.obstacles.count_range", "[-1, 2]"),
    ({"obstacles__count_range": [3, 1]}, "environment.obstacles.count_range", "[3, 1]"),
    ({"obstacles__count_range": [1.5, 2]}, "environment.obstacles.count_range", "[1.5, 2]"),
    ({"obstacles__width_range": [0.04, 0.9]}, "environment.obstacles.width_range", "0.9"),
    ({"obstacles__height_range": [0.3, 0.1]}, "environment.obstacles.height_range", "[0.3, 0.1]"),
    ({"obstacles__height_range": [0.0, 0.1]}, "environment.obstacles", "height_range"),
    ({"obstacles__shapes": ["sphere"]}, "environment.obstacles.shapes", "['sphere']"),
    ({"obstacles__front_share": 2}, "environment.obstacles.front_share", "2"),
    ({"obstacles__max_top_z": 0.2}, "environment.obstacles.max_top_z", "0.2"),
    ({"obstacles": None}, "environment.obstacles", "None"),
    ({"clearance": -1}, "environment.clearance", "-1"),
    ({"max_attempts": 0}, "environment.max_attempts", "0"),
    ({"restarts": "many"}, "environment.restarts", "'many'"),
])
def test_bad_settings_name_the_key(changes, key, shown):
    with pytest.raises(ValueError) as err:
        make_environment(env_with(**changes))
    assert key in str(err.value) and shown in str(err.value)


def test_placement_failure_names_the_keys_to_loosen(corpus):
    env = env_with(placement__x_range=[0.06, 0.08], placement__y_range=[0.0, 0.02], max_attempts=20, restarts=1)
    with pytest.raises(RuntimeError) as err:
        sample_scene(env, corpus, 3, "train", SEEDS[0])
    assert "'varied_tabletop'" in str(err.value) and "environment.placement.x_range" in str(err.value)


def test_validate_config_catches_a_bad_environment():
    from pipeline.validate import ConfigError, validate_config
    from tests.conftest import compose_config

    cfg = compose_config(["+experiment=varied_tabletop", "environment.obstacles.count_range=[2,1]"])
    with pytest.raises(ConfigError, match=r"environment\.obstacles\.count_range"):
        validate_config(cfg)
    validate_config(compose_config(["+experiment=varied_tabletop"]))


def test_cli_refuses_a_bad_environment_before_any_task(tmp_path):
    store = tmp_path / "store"
    proc = subprocess.run([sys.executable, "-m", "pipeline", "+experiment=varied_tabletop",
                           f"hydra.run.dir={tmp_path / 'run'}", f"store.root={store}",
                           "environment.table.top_z_range=[0.2,-0.2]"],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0
    assert "environment.table.top_z_range" in proc.stderr and "[0.2, -0.2]" in proc.stderr
    assert not store.exists() or not any(store.iterdir())
