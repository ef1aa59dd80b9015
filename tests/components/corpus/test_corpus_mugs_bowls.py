import hashlib
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from components.corpus import Corpus, ObjectClass, register_object_class

CFG = {"name": "mugs_bowls", "classes": ["mug", "bowl"], "instances_per_class": 50, "test_fraction": 0.2, "seed": 0}
ROOT = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def corpus():
    return Corpus.from_config(CFG)


def _all_instances(corpus):
    return corpus.instances("train") + corpus.instances("test")


def _rim_radii(vertices):
    """Radii of the vertices on the top plane (the rim): inner and outer wall."""
    top = vertices[np.isclose(vertices[:, 2], vertices[:, 2].max(), atol=1e-6)]
    return np.linalg.norm(top[:, :2].astype(np.float64), axis=1)


def test_every_instance_is_a_closed_volume_in_the_object_frame(corpus):
    for inst in _all_instances(corpus):
        vertices, faces = corpus.mesh_arrays(inst)
        assert vertices.dtype == np.float32 and faces.dtype == np.int32
        assert vertices.shape[1] == 3 and faces.shape[1] == 3
        assert len(faces) <= 4000, inst.id  # moderate meshes
        mesh = corpus.mesh(inst)
        assert mesh.is_watertight and mesh.is_volume, inst.id
        assert mesh.body_count == 1, inst.id
        assert vertices[:, 2].min() == 0.0, inst.id  # bottom exactly at z = 0
        # Genus: a mug's handle makes one hole (Euler characteristic 0); a bowl is a sphere topologically.
        assert mesh.euler_number == (0 if inst.cls == "mug" else 2), inst.id


def test_mug_sizes_suit_the_gripper(corpus):
    for inst in _all_instances(corpus):
        if inst.cls != "mug":
            continue
        vertices = corpus.mesh_arrays(inst)[0].astype(np.float64)
        height = vertices[:, 2].max()
        rim = _rim_radii(vertices)
        outer_radius, wall = rim.max(), rim.max() - rim.min()
        assert 0.07 <= height <= 0.11, inst.id
        assert 0.060 <= 2 * outer_radius <= 0.085 + 1e-6, inst.id
        assert 0.003 - 1e-5 <= wall <= 0.006 + 1e-5, inst.id
        # Body centred on the axis: the side away from the handle (-x) and both y sides are at the body radius.
        assert -vertices[:, 0].min() <= outer_radius + 1e-6
        assert abs(vertices[:, 1].max() + vertices[:, 1].min()) < 1e-6
        # The handle sticks out along +x, leaving room for a finger.
        assert vertices[:, 0].max() > outer_radius + 0.015, inst.id
        assert corpus.mesh(inst).metadata["name"] == inst.id


def test_bowl_sizes_and_rims_are_graspable(corpus):
    for inst in _all_instances(corpus):
        if inst.cls != "bowl":
            continue
        vertices = corpus.mesh_arrays(inst)[0].astype(np.float64)
        rim = _rim_radii(vertices)
        assert 0.04 <= vertices[:, 2].max() <= 0.07, inst.id
        assert 0.10 <= 2 * rim.max() <= 0.16 + 1e-6, inst.id
        assert 0.003 - 1e-5 <= rim.max() - rim.min() <= 0.006 + 1e-5, inst.id
        np.testing.assert_allclose(vertices[:, :2].min(axis=0), -vertices[:, :2].max(axis=0), atol=1e-6)
        # Curved profile: the flat foot is much narrower than the rim.
        foot = vertices[vertices[:, 2] == 0.0]
        assert np.linalg.norm(foot[:, :2], axis=1).max() < 0.6 * rim.max(), inst.id


def test_dimensions_are_reported_and_match_the_mesh(corpus):
    inst = corpus.instances("train", "mug")[0]
    dims = corpus.classes["mug"].dimensions(inst.id)
    vertices = corpus.mesh_arrays(inst)[0]
    assert vertices[:, 2].max() == pytest.approx(dims["height"], abs=1e-6)


def _digest(vertices, faces):
    return hashlib.sha256(vertices.tobytes() + faces.tobytes()).hexdigest()


def test_meshes_are_a_function_of_the_id_alone(corpus):
    other = Corpus.from_config({**CFG, "seed": 7})  # another split, same instances
    for instance_id in ("mug_007", "bowl_031"):
        assert _digest(*corpus.mesh_arrays(instance_id)) == _digest(*other.mesh_arrays(instance_id))
    assert _digest(*corpus.mesh_arrays("mug_007")) != _digest(*corpus.mesh_arrays("mug_008"))
    # Same bytes in a fresh process (no shared caches, another hash salt).
    code = ("import hashlib; from components.corpus import Corpus; "
            f"v, f = Corpus.from_config({CFG!r}).mesh_arrays('mug_007'); "
            "print(hashlib.sha256(v.tobytes() + f.tobytes()).hexdigest())")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True,
                         env={"PYTHONHASHSEED": "123", "PATH": ""})
    assert out.stdout.strip() == _digest(*corpus.mesh_arrays("mug_007"))


def test_mesh_is_a_fresh_copy_and_cached_arrays_are_read_only(corpus):
    mesh = corpus.mesh("bowl_003")
    mesh.apply_translation([1.0, 0.0, 0.0])
    assert corpus.mesh("bowl_003").vertices[:, 0].min() < 0.0
    vertices, _ = corpus.mesh_arrays("bowl_003")
    with pytest.raises(ValueError):
        vertices[0, 0] = 1.0


def test_split_is_disjoint_complete_and_deterministic(corpus):
    train, test = corpus.instances("train"), corpus.instances("test")
    train_ids, test_ids = {i.id for i in train}, {i.id for i in test}
    assert not train_ids & test_ids
    assert len(train_ids | test_ids) == 100
    for cls in ("mug", "bowl"):
        assert len(corpus.instances("test", cls)) == 10 and len(corpus.instances("train", cls)) == 40
    assert all(i.split == "train" for i in train) and all(i.split == "test" for i in test)
    assert [i.id for i in Corpus.from_config(CFG).instances("test")] == [i.id for i in test]
    assert {i.id for i in Corpus.from_config({**CFG, "seed": 1}).instances("test")} != test_ids
    assert corpus.instance("mug_007").id == "mug_007"


def test_every_class_is_in_both_splits_even_when_tiny():
    small = Corpus.from_config({**CFG, "instances_per_class": 2, "test_fraction": 0.01})
    for split in ("train", "test"):
        assert {i.cls for i in small.instances(split)} == {"mug", "bowl"}


def test_sample_is_uniform_over_classes_and_stays_in_the_split(corpus):
    picks = corpus.sample("test", 4000, np.random.default_rng(0))
    assert all(p.split == "test" for p in picks)
    mug_fraction = np.mean([p.cls == "mug" for p in picks])
    assert abs(mug_fraction - 0.5) < 0.03
    counts = np.unique([p.id for p in picks if p.cls == "bowl"], return_counts=True)[1]
    assert len(counts) == 10 and counts.min() > 0.5 * counts.mean()  # every test bowl, roughly evenly
    again = corpus.sample("test", 4000, np.random.default_rng(0))
    assert [p.id for p in again] == [p.id for p in picks]


@pytest.mark.parametrize("change, key", [
    ({"classes": ["mug", "teapot"]}, "corpus.classes"),
    ({"classes": []}, "corpus.classes"),
    ({"classes": ["mug", "mug"]}, "corpus.classes"),
    ({"classes": [{"name": "mug", "handles": 2}]}, "corpus.classes"),
    ({"instances_per_class": 1}, "corpus.instances_per_class"),
    ({"instances_per_class": 2.5}, "corpus.instances_per_class"),
    ({"test_fraction": 1.0}, "corpus.test_fraction"),
    ({"test_fraction": "0.2"}, "corpus.test_fraction"),
    ({"seed": "zero"}, "corpus.seed"),
])
def test_bad_config_names_the_key_and_value(change, key):
    with pytest.raises(ValueError, match=key):
        Corpus.from_config({**CFG, **change})


def test_unknown_corpus_name_without_classes_is_refused():
    with pytest.raises(ValueError, match="corpus.name.*'shapenet_all'"):
        Corpus.from_config({"name": "shapenet_all"})
    assert Corpus.from_config({"name": "mugs_bowls"}).class_names == ["mug", "bowl"]


def test_bad_split_and_unknown_ids_are_refused(corpus):
    with pytest.raises(ValueError, match="split"):
        corpus.instances("validation")
    with pytest.raises(ValueError, match="mug_999"):
        corpus.mesh("mug_999")


def _block_arrays(instance_id):
    box = trimesh.creation.box(extents=(0.05, 0.05, 0.1))
    box.apply_translation((0.0, 0.0, 0.05))
    return np.asarray(box.vertices, dtype=np.float32), np.asarray(box.faces, dtype=np.int32)


def _block_factory(options):
    """A stand-in for a real-mesh loader: a fixed number of instances, an option from the config entry."""
    return ObjectClass(name="test_block", arrays=_block_arrays, max_instances=options.get("n", 3))


def test_registered_classes_extend_a_corpus():
    register_object_class("test_block", _block_factory)
    corpus = Corpus.from_config({"name": "blocks", "classes": ["mug", {"name": "test_block", "n": 4}],
                                 "instances_per_class": 4, "test_fraction": 0.25, "seed": 0})
    assert {i.cls for i in corpus.instances("test")} == {"mug", "test_block"}
    assert corpus.mesh("test_block_001").is_watertight
    with pytest.raises(ValueError, match="instances_per_class"):
        Corpus.from_config({"name": "blocks", "classes": ["test_block"], "instances_per_class": 5})
