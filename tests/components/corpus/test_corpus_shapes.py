"""Bottles (mugs_bowls_bottles) and the 33 procedural classes of clutter33."""
import numpy as np
import pytest
import trimesh

from components.corpus import Corpus
from components.corpus.shapes import CLUTTER33, shape_dimensions
from components.grasps import GraspParams, propose_grasps
from components.world import sample_scene, scene_seed
from components.world.scene import SceneGeometry, SceneObject
from pipeline.stages import camera_from_config
from tests.conftest import compose_config


@pytest.fixture(scope="module")
def clutter():
    return Corpus.from_config(compose_config(["+experiment=tabletop_3dnet"])["corpus"])


@pytest.fixture(scope="module")
def bottles_cfg():
    return compose_config(["+experiment=tabletop_bottles"])


def test_presets_and_experiments(clutter, bottles_cfg):
    assert clutter.class_names == list(CLUTTER33) and len(set(CLUTTER33)) == 33
    assert Corpus.from_config(bottles_cfg["corpus"]).class_names == ["mug", "bowl", "bottle"]
    assert compose_config(["+experiment=tabletop_3dnet"])["scene"]["n_objects"] == 10


def test_every_clutter_instance_is_a_closed_volume_in_the_object_frame(clutter):
    for name in CLUTTER33:
        for inst in clutter.instances("train", name)[:4] + clutter.instances("test", name)[:2]:
            vertices, faces = clutter.mesh_arrays(inst)
            assert vertices.dtype == np.float32 and faces.dtype == np.int32 and len(faces) <= 4000, inst.id
            mesh = clutter.mesh(inst)
            assert mesh.is_watertight and mesh.is_volume and mesh.body_count == 1, inst.id
            assert vertices[:, 2].min() == 0.0, inst.id
            lo, hi = vertices.min(0), vertices.max(0)
            assert abs(lo[0] + hi[0]) < 2e-3 and abs(lo[1] + hi[1]) < 2e-3 or name == "mug", inst.id  # centred
            assert np.all(hi - lo > 0.005) and np.all(hi - lo < 0.28), (inst.id, hi - lo)


def test_instances_vary_within_a_class_and_are_a_function_of_the_id(clutter):
    for name in CLUTTER33:
        a, b = clutter.instances("train", name)[:2]
        va, vb = clutter.mesh_arrays(a)[0], clutter.mesh_arrays(b)[0]
        assert va.shape != vb.shape or not np.array_equal(va, vb), name
    again = Corpus.from_config(compose_config(["+experiment=tabletop_3dnet"])["corpus"])
    for name in CLUTTER33[:5]:
        inst = clutter.instances("test", name)[0]
        np.testing.assert_array_equal(clutter.mesh_arrays(inst)[0], again.mesh_arrays(inst.id)[0])


def test_split_is_instance_level_and_sampling_uniform_over_classes(clutter):
    train, test = {i.id for i in clutter.instances("train")}, {i.id for i in clutter.instances("test")}
    val = {i.id for i in clutter.instances("val")}
    assert not train & test and not val & (train | test) and len(train) + len(val) + len(test) == 33 * 20
    assert len(val) == 33 * 2  # val_fraction 0.1 of 20 per class
    for name in CLUTTER33:
        assert len(clutter.instances("test", name)) == 4
    drawn = clutter.sample("train", 33 * 300, np.random.default_rng(0))
    counts = np.array([sum(1 for d in drawn if d.cls == name) for name in CLUTTER33])
    assert all(d.split == "train" for d in drawn)
    assert counts.min() > 300 * 0.75 and counts.max() < 300 * 1.25


def _single_object_scene(corpus, inst, env):
    vertices, faces = corpus.mesh_arrays(inst)
    pose = np.eye(4)
    pose[:3, 3] = (0.55, 0.0, env["table"]["top_z"])
    from components.world.tabletop import Tabletop

    obstacle = Tabletop.from_dict(env).obstacle_arrays()
    return SceneGeometry("tabletop", [SceneObject(inst.id, inst.cls, inst.split, vertices, faces, pose)], *obstacle)


def test_every_clutter_class_is_graspable_by_the_gripper(clutter):
    """Scaled to the 8 cm gripper: the proposal sampler finds grasps on every class (two instances each)."""
    cfg = compose_config(["+experiment=tabletop_3dnet"])
    camera = camera_from_config(cfg["camera"])
    params = GraspParams.from_dict(cfg["grasps"])
    for name in CLUTTER33:
        for inst in clutter.instances("train", name)[:2]:
            proposals = propose_grasps(_single_object_scene(clutter, inst, cfg["environment"]), camera, params, 0)
            assert len(proposals) >= 5, inst.id


def test_ten_objects_place_on_the_tabletop_for_twenty_seeds(clutter):
    env = compose_config(["+experiment=tabletop_3dnet"])["environment"]
    for i in range(20):
        scene = sample_scene(env, clutter, 10, "train" if i % 2 else "test", scene_seed(0, "train", i))
        assert len(scene.objects) == 10


def test_bottles_have_body_shoulder_and_a_narrow_neck(bottles_cfg):
    corpus = Corpus.from_config(bottles_cfg["corpus"])
    for inst in corpus.instances("train", "bottle") + corpus.instances("test", "bottle"):
        dims = shape_dimensions("bottle", inst.id)
        mesh = corpus.mesh(inst)
        assert mesh.is_watertight and mesh.is_volume, inst.id
        v = np.asarray(mesh.vertices)
        radius = np.linalg.norm(v[:, :2], axis=1)
        assert 0.075 - 1e-4 <= 2 * radius.max() <= 0.095 + 1e-4
        neck = np.abs(v[:, 2] - (dims["body_height"] + dims["shoulder_height"])) < 1e-5  # the neck's foot
        assert 0.02 - 1e-4 <= 2 * radius[neck].max() <= 0.03 + 1e-4, inst.id
        assert v[:, 2].max() == pytest.approx(dims["body_height"] + dims["shoulder_height"] + dims["neck_height"],
                                              abs=1e-5)


def test_most_bottle_proposals_land_on_the_neck_or_shoulder(bottles_cfg):
    cfg = bottles_cfg
    corpus = Corpus.from_config({**cfg["corpus"], "classes": ["bottle"]})
    camera = camera_from_config(cfg["camera"])
    params = GraspParams.from_dict(cfg["grasps"])
    upper = total = 0
    for i in range(6):
        scene = sample_scene(cfg["environment"], corpus, 3, "train", scene_seed(0, "train", i))
        p = propose_grasps(scene, camera, params, seed=0)
        world = p.point @ camera.world_from_camera[:3, :3].T + camera.world_from_camera[:3, 3]
        for k, obj in enumerate(scene.objects):
            local = (world[p.object_index == k] - obj.world_from_object[:3, 3]) @ obj.world_from_object[:3, :3]
            upper += int((local[:, 2] > shape_dimensions("bottle", obj.id)["body_height"]).sum())
            total += len(local)
    assert total > 100 and upper / total > 0.5, (upper, total)
