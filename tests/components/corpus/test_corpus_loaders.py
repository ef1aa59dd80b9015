"""corpus=shapenet and corpus=3dnet on tiny folders built from pybullet_data's meshes."""
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from components.corpus import Corpus

sys.path.insert(0, str(Path(__file__).parent))
from mesh_folders import DATA, SOURCES, SYNSETS, make_3dnet, make_shapenet, source_mesh  # noqa: E402

from tests.conftest import compose_config  # noqa: E402


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    base = tmp_path_factory.mktemp("meshes")
    return make_shapenet(base / "shapenet"), make_3dnet(base / "3dnet")


def corpus_cfg(group, root, **extra):
    cfg = compose_config([f"corpus={group}", f"corpus.root={root}"])["corpus"]
    return {**cfg, **extra}


def _check_object_frame(corpus, lo_hi=(0.05, 0.075)):
    from scipy.spatial import ConvexHull

    for inst in corpus.instances("train") + corpus.instances("test"):
        vertices, faces = corpus.mesh_arrays(inst)
        assert vertices.dtype == np.float32 and faces.dtype == np.int32
        v = vertices.astype(np.float64)
        assert v[:, 2].min() == 0.0
        lo, hi = v.min(0), v.max(0)
        assert abs(lo[0] + hi[0]) < 1e-5 and abs(lo[1] + hi[1]) < 1e-5
        # the footprint's smallest width (any direction) is the target size
        pts = v[ConvexHull(v[:, :2]).vertices, :2]
        angles = np.linspace(0, np.pi, 721)
        widths = [np.ptp(pts @ [np.cos(a), np.sin(a)]) for a in angles]
        assert lo_hi[0] - 1e-4 <= min(widths) <= lo_hi[1] + 1e-4, inst.id
        mesh = corpus.mesh(inst)
        assert mesh.is_watertight and mesh.is_volume, inst.id  # non_watertight=hull


def test_shapenet_layout_by_name_and_synset(folders):
    shapenet, _ = folders
    corpus = Corpus.from_config(corpus_cfg("shapenet", shapenet))
    assert corpus.class_names == ["mug", "bowl", "bottle"] and corpus.skipped == []
    for name in corpus.class_names:
        # three files: one per pool (test, val with corpus.val_fraction, train)
            assert [len(corpus.instances(s, name)) for s in ("train", "val", "test")] == [1, 1, 1]
    _check_object_frame(corpus)
    by_id = Corpus.from_config(corpus_cfg("shapenet", shapenet, classes=[SYNSETS["mug"], "bowl"]))
    assert by_id.class_names == [SYNSETS["mug"], "bowl"]
    mug = corpus.instances("train", "mug")[0]
    np.testing.assert_array_equal(by_id.mesh_arrays(f"{SYNSETS['mug']}_{mug.index:03d}")[0], corpus.mesh_arrays(mug)[0])


def test_shapenet_models_are_turned_upright(folders):
    """ShapeNet files are y-up (the folder builder turned the z-up sources); loaded meshes are z-up again."""
    shapenet, _ = folders
    corpus = Corpus.from_config(corpus_cfg("shapenet", shapenet, non_watertight="keep"))
    for name in ("bowl", "bottle"):
        for inst in corpus.instances("train", name) + corpus.instances("test", name):
            key = corpus.classes[name].instance_keys[inst.index]
            k = int(Path(key).parts[1][len(name):len(name) + 2])
            source = source_mesh(SOURCES[name][k])
            extents = corpus.mesh(inst).extents
            ratio = extents / source.extents
            np.testing.assert_allclose(ratio, ratio[0], rtol=1e-3)  # a uniform scale of the z-up source


def test_3dnet_layout_classes_are_folders(folders):
    _, threednet = folders
    corpus = Corpus.from_config(corpus_cfg("3dnet", threednet))
    assert corpus.class_names == ["bottle", "bowl", "mug"]
    _check_object_frame(corpus)
    ids = {s: [i.id for i in corpus.instances(s)] for s in ("train", "test")}
    again = Corpus.from_config(corpus_cfg("3dnet", threednet))
    assert ids == {s: [i.id for i in again.instances(s)] for s in ("train", "test")}
    assert not set(ids["train"]) & set(ids["test"])
    # instances_per_class picks a fixed subset
    two = Corpus.from_config(corpus_cfg("3dnet", threednet, instances_per_class=2))
    assert all(len(two.instances("train", c)) + len(two.instances("test", c)) == 2 for c in two.class_names)


def test_non_watertight_meshes_fall_back_to_their_hull_or_are_kept(folders, tmp_path):
    root = tmp_path / "open"
    (root / "mug").mkdir(parents=True)
    for k, rel in enumerate(["objects/mug.obj", "random_urdfs/005/005.obj"]):
        source_mesh(rel).export(root / "mug" / f"m{k}.ply")
    assert not source_mesh("objects/mug.obj").is_watertight
    hull = Corpus.from_config(corpus_cfg("3dnet", root))
    keep = Corpus.from_config(corpus_cfg("3dnet", root, non_watertight="keep"))
    index = [i for i, key in enumerate(hull.classes["mug"].instance_keys) if key.endswith("m0.ply")][0]
    assert hull.mesh(f"mug_{index:03d}").is_watertight
    assert not keep.mesh(f"mug_{index:03d}").is_watertight


@pytest.fixture
def bad_folder(folders, tmp_path):
    root = tmp_path / "bad"
    shutil.copytree(folders[1], root)
    good = (root / "mug" / sorted(p.name for p in (root / "mug").iterdir())[0]).read_bytes()
    (root / "mug" / "truncated.ply").write_bytes(good[: len(good) // 3])
    (root / "bowl" / "empty.ply").write_bytes(b"")
    source_mesh("cloth_z_up.obj").export(root / "bottle" / "flat.ply")  # a flat sheet: zero volume
    return root


@pytest.mark.parametrize("bad", ["mug/truncated.ply", "bowl/empty.ply", "bottle/flat.ply"])
def test_a_bad_file_stops_the_run_naming_it(bad_folder, bad):
    cls = bad.split("/")[0]
    with pytest.raises(ValueError, match=str(bad_folder / bad).replace(".", r"\.")):
        Corpus.from_config(corpus_cfg("3dnet", bad_folder, classes=[cls]))


def test_skip_bad_skips_warns_and_counts(bad_folder):
    with pytest.warns(RuntimeWarning, match="skipping bad mesh"):
        corpus = Corpus.from_config(corpus_cfg("3dnet", bad_folder, skip_bad=True))
    assert sorted(Path(p).name for p, _ in corpus.skipped) == ["empty.ply", "flat.ply", "truncated.ply"]
    assert all(sum(len(corpus.instances(s, c)) for s in ("train", "val", "test")) == 3 for c in corpus.class_names)


def test_root_missing_or_empty_names_corpus_root(tmp_path):
    with pytest.raises(ValueError, match="corpus.root is not set"):
        Corpus.from_config(compose_config(["corpus=3dnet"])["corpus"])
    with pytest.raises(ValueError, match="corpus.root=.*is not a folder"):
        Corpus.from_config(corpus_cfg("shapenet", tmp_path / "nowhere"))
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="corpus.root=.*is empty"):
        Corpus.from_config(corpus_cfg("3dnet", tmp_path / "empty"))
    with pytest.raises(ValueError, match="class 'mug'.*no folder"):
        Corpus.from_config(corpus_cfg("shapenet", tmp_path / "empty"))


def test_the_pybullet_sources_exist():
    for files in SOURCES.values():
        for rel in files:
            assert (DATA / rel).is_file(), rel
