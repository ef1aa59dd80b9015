import os
from pathlib import Path

import numpy as np
import pytest
import zarr

from pipeline.engine.stage import StageOutput
from pipeline.engine.store import Store, StoreError


def _output():
    return StageOutput({"a": np.arange(6, dtype=np.float32).reshape(2, 3), "meshes/0/faces": np.zeros((0, 3), np.int32)},
                       {"extra": [1, 2]})


def test_write_then_read_round_trip(tmp_path):
    store = Store(tmp_path / "s")
    store.prepare()
    path = store.write("scene", "k1", _output(), {"stage": "scene", "key": "k1", "params": {}, "inputs": {}})
    assert path == store.path("scene", "k1") and store.exists("scene", "k1")
    view = store.open("scene", "k1")
    np.testing.assert_array_equal(view["a"], np.arange(6, dtype=np.float32).reshape(2, 3))
    assert view["meshes/0/faces"].shape == (0, 3)
    assert view.attrs["extra"] == [1, 2] and view.attrs["stage"] == "scene"
    # An independent reader sees a plain Zarr v3 group.
    group = zarr.open_group(str(path), mode="r")
    assert group.metadata.zarr_format == 3 and group["a"].dtype == np.float32
    assert store.verify("scene", "k1") == []


def test_failed_write_leaves_nothing_visible(tmp_path):
    store = Store(tmp_path / "s")
    store.prepare()
    bad = StageOutput({"a": np.zeros(3)}, {"not_json": object()})
    with pytest.raises(TypeError):
        store.write("scene", "k2", bad, {})
    assert not store.exists("scene", "k2")
    assert os.listdir(tmp_path / "s" / "scene") == []  # the temp group is gone too


def test_altered_array_is_detected(tmp_path):
    store = Store(tmp_path / "s")
    store.prepare()
    path = store.write("scene", "k3", _output(), {})
    group = zarr.open_group(str(path), mode="r+")
    group["a"][0, 0] = 42.0
    assert store.verify("scene", "k3") == ["a"]


def test_unwritable_store_is_named(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(StoreError, match="store.root="):
        Store(blocker / "store").prepare()


def test_incompatible_format_is_refused(tmp_path):
    store = Store(tmp_path / "s")
    store.prepare()
    path = store.write("scene", "k4", _output(), {})
    group = zarr.open_group(str(path), mode="r+")
    group.attrs["store_format"] = 999
    with pytest.raises(StoreError, match="store format 999"):
        store.open("scene", "k4")


# ---------------------------------------------------------------- fsspec URLs, verification, housekeeping

import json  # noqa: E402
import time  # noqa: E402
import uuid  # noqa: E402

from pipeline.engine.store import MARKER, CorruptArtifact  # noqa: E402


def _files(root) -> dict[str, bytes]:
    out = {}
    for folder, dirs, names in os.walk(root):
        dirs[:] = [d for d in dirs if not d.startswith(".")]
        for name in names:
            if not name.startswith("."):
                path = os.path.join(folder, name)
                out[os.path.relpath(path, root)] = Path(path).read_bytes()
    return out


@pytest.fixture
def memory_root():
    root = f"memory://reachfcn-{uuid.uuid4().hex}"
    yield root
    import fsspec

    fs = fsspec.filesystem("memory")
    if fs.exists(root[len("memory://"):]):
        fs.rm(root[len("memory://"):], recursive=True)


def test_memory_url_round_trip(memory_root):
    store = Store(memory_root)
    store.prepare()
    assert store.url and str(store.root).startswith("memory://")
    path = store.write("scene", "k1", _output(), {"stage": "scene", "key": "k1", "params": {}, "inputs": {}})
    assert path == store.path("scene", "k1") and str(path).endswith("/scene/k1")
    assert store.exists("scene", "k1")
    view = store.open("scene", "k1")
    np.testing.assert_array_equal(view["a"], np.arange(6, dtype=np.float32).reshape(2, 3))
    assert view.attrs["extra"] == [1, 2]
    assert store.verify("scene", "k1") == [] and store.problems("scene", "k1", full=True) == []
    # Nothing but the artifact and the format marker: the temp prefix is gone.
    names = store.files.fs.find(store.files.base)
    assert all("/scene/k1/" in n or n.endswith(MARKER) for n in names), names


def test_file_url_writes_the_same_bytes_as_a_plain_path(tmp_path):
    local, url = Store(tmp_path / "plain"), Store(f"file://{tmp_path / 'url'}")
    for store in (local, url):
        store.prepare()
        store.write("scene", "k1", _output(), {"stage": "scene", "key": "k1"})
    assert url.path("scene", "k1") == f"file://{tmp_path / 'url'}/scene/k1"
    assert _files(tmp_path / "plain") == _files(tmp_path / "url") != {}
    assert url.verify("scene", "k1") == []


def test_url_store_second_writer_discards_its_copy(memory_root):
    first, second = Store(memory_root), Store(memory_root)
    first.prepare()
    first.write("scene", "k1", _output(), {})
    second.write("scene", "k1", _output(), {})
    assert not [n for n in first.files.fs.find(first.files.base) if "/." in n and not n.endswith(MARKER)]
    assert first.verify("scene", "k1") == []


def test_url_store_partial_move_is_not_an_artifact(memory_root):
    """An object-store move that died before the group's zarr.json arrived leaves no artifact; the next
    write completes it (same key, same bytes)."""
    store = Store(memory_root)
    store.prepare()
    store.write("scene", "k1", _output(), {})
    store.files.fs.rm_file(store.files.path("scene", "k1", "zarr.json"))
    assert not store.exists("scene", "k1")
    store.write("scene", "k1", _output(), {})
    assert store.exists("scene", "k1") and store.verify("scene", "k1") == []


@pytest.mark.parametrize("kind", ["local", "memory"])
def test_corrupt_artifact_is_reported_and_quarantined(tmp_path, memory_root, kind):
    store = Store(tmp_path / "s" if kind == "local" else memory_root)
    store.prepare()
    store.write("scene", "k1", _output(), {"stage": "scene", "key": "k1"})
    if kind == "local":
        zarr.open_group(str(store.path("scene", "k1")), mode="r+")["a"][0, 0] = 42.0
    else:
        from zarr.storage import FsspecStore

        zarr.open_group(store=FsspecStore.from_url(store.path("scene", "k1")), mode="r+")["a"][0, 0] = 42.0
    assert store.problems("scene", "k1", full=False) == []  # metadata alone looks fine
    assert store.problems("scene", "k1", full=True) == ["array 'a' does not match its checksum"]
    with pytest.raises(CorruptArtifact, match="array 'a' does not match its recorded checksum"):
        store.open("scene", "k1")["a"]
    moved = store.quarantine("scene", "k1")
    assert ".corrupt-k1-" in str(moved) and not store.exists("scene", "k1")
    assert store.quarantine("scene", "k1") is None  # already gone: another run moved it


def test_truncated_metadata_is_a_problem_not_a_crash(tmp_path):
    store = Store(tmp_path / "s")
    store.prepare()
    path = store.write("scene", "k1", _output(), {})
    meta = path / "zarr.json"
    meta.write_bytes(meta.read_bytes()[:40])
    [problem] = store.problems("scene", "k1", full=True)
    assert "is unreadable" in problem and str(path) in problem


def test_foreign_format_is_not_corruption(tmp_path):
    store = Store(tmp_path / "s")
    store.prepare()
    path = store.write("scene", "k1", _output(), {})
    zarr.open_group(str(path), mode="r+").attrs["store_format"] = 999
    with pytest.raises(StoreError, match="store format 999"):
        store.problems("scene", "k1", full=True)


def test_format_marker_is_written_then_checked(tmp_path):
    store = Store(tmp_path / "s")
    store.prepare()
    assert json.loads((tmp_path / "s" / MARKER).read_text()) == {"store_format": 1}
    (tmp_path / "s" / MARKER).write_text(json.dumps({"store_format": 0}))
    with pytest.raises(StoreError, match="holds a store of format 0"):
        Store(tmp_path / "s").prepare()


def test_object_arrays_are_refused(tmp_path):
    store = Store(tmp_path / "s")
    store.prepare()
    with pytest.raises(TypeError, match="no pickle"):
        store.write("scene", "k1", StageOutput({"a": np.array([{"x": 1}], dtype=object)}), {})
    assert not store.exists("scene", "k1") and os.listdir(tmp_path / "s" / "scene") == []


def test_stale_temp_folders_are_cleaned_fresh_ones_kept(tmp_path):
    store = Store(tmp_path / "s")
    store.prepare()
    old, fresh = tmp_path / "s" / "scene" / ".tmp-k1-old", tmp_path / "s" / "scene" / ".tmp-k2-new"
    for folder in (old, fresh):
        folder.mkdir(parents=True)
        (folder / "zarr.json").write_text("{}")
    past = time.time() - 7200
    for path in (old / "zarr.json", old):
        os.utime(path, (past, past))
    assert store.clean_tmp(3600) == [str(old)]
    assert not old.exists() and fresh.exists()
    Store(tmp_path / "s").prepare(clean_tmp_after_s=0)  # prepare cleans too (here: everything stale)
    assert not fresh.exists()


def test_pipeline_runs_into_a_memory_store(memory_root, tmp_path):
    """The whole smoke DAG in-process (threads) into memory://: every artifact verifies."""
    import pipeline.stages  # noqa: F401
    from pipeline.__main__ import run
    from tests.conftest import compose_config

    config = compose_config(["+experiment=smoke", "scene.n_train=1", "scene.n_test=1", "progress=false",
                             "executor=threads"],
                            store_root=memory_root)
    manifest = run(config, tmp_path / "run")
    store = Store(memory_root)
    assert manifest["store"] == str(store.root)
    assert {t["status"] for t in manifest["tasks"]} == {"computed"}
    for task in manifest["tasks"]:
        assert task["path"] == store.path(task["stage"], task["key"])
        assert store.verify(task["stage"], task["key"]) == []
    again = run(config, tmp_path / "run2")
    assert {t["status"] for t in again["tasks"]} == {"cached"}
    assert again["metrics"] == manifest["metrics"]


def test_work_lock_lets_one_run_at_a_time_use_a_keys_work_dir(tmp_path):
    """Two runs on one store that train the same key: the second waits until the first has written (and
    dropped its checkpoints), instead of resuming from files the first is about to remove."""
    import threading
    import time

    from pipeline.engine.store import Store

    store = Store(tmp_path / "store")
    held, release, order = threading.Event(), threading.Event(), []

    def first():
        with store.work_lock("train", "k"):
            held.set()
            release.wait(10)
            order.append("first done")

    def second():
        with store.work_lock("train", "k"):
            order.append("second in")

    a = threading.Thread(target=first)
    a.start()
    assert held.wait(10)
    b = threading.Thread(target=second)
    b.start()
    time.sleep(0.3)
    assert order == []  # still waiting for the first
    release.set()
    a.join(10)
    b.join(10)
    assert order == ["first done", "second in"]
    with store.work_lock("train", "other"):  # other keys do not wait
        pass


def _tree(root: Path) -> dict[str, bytes]:
    """Every file (and folder, as None) under root by relative path."""
    out = {}
    for folder, dirs, files in os.walk(root):
        for name in dirs:
            out[os.path.relpath(os.path.join(folder, name), root) + "/"] = None
        for name in files:
            path = os.path.join(folder, name)
            out[os.path.relpath(path, root)] = Path(path).read_bytes()
    return out


def test_direct_writer_writes_the_bytes_zarr_writes(tmp_path):
    """The store writes artifacts without zarr's API (pipeline.engine.store._write_group_direct): same files, same
    bytes as zarr 3's own calls, for every dtype it takes, empty, all-fill and -0.0 arrays, nested groups. Against
    the installed zarr (requirements.lock's): a zarr that writes other metadata fails here, while reading stays
    sound (the reader sends any other form to zarr)."""
    from pipeline.engine.store import _DirectReader, _write_group_direct, _write_group_zarr

    rng = np.random.default_rng(0)
    arrays = {}
    for dtype in ("bool", "int8", "int16", "int32", "int64", "uint8", "uint16", "uint32", "uint64", "float16",
                  "float32", "float64"):
        values = rng.normal(size=(3, 4)) * 50
        arrays[f"{dtype}/full"] = (values > 0) if dtype == "bool" else values.astype(dtype)
        arrays[f"{dtype}/zeros"] = np.zeros((5,), dtype)  # all fill: no chunk file
        arrays[f"{dtype}/one"] = np.ones((1,), dtype)
        arrays[f"{dtype}/empty"] = np.zeros((0, 3), dtype)
    arrays["float32/negative_zero"] = np.array([-0.0, 0.0], np.float32)  # -0.0 is not the fill value, bitwise
    arrays["float64/nan"] = np.array([np.nan, 1.0])
    arrays["deep/a/b/c"] = np.arange(24, dtype=np.int32).reshape(2, 3, 4)
    arrays["top"] = np.arange(3.0)
    prepared = {name: (array, tuple(f"{name.split('/')[-1]}_dim{i}" for i in range(array.ndim)))
                for name, array in sorted(arrays.items())}
    attrs = {"stage": "x", "nested": {"b": [1, 2.5, None], "a": "text"}, "checksums": {}}
    _write_group_zarr(str(tmp_path / "zarr"), prepared, attrs)
    _write_group_direct(str(tmp_path / "direct"), prepared, attrs)
    expected, written = _tree(tmp_path / "zarr"), _tree(tmp_path / "direct")
    assert sorted(written) == sorted(expected)
    assert [name for name in expected if written[name] != expected[name]] == []
    group = zarr.open_group(str(tmp_path / "direct"), mode="r")  # zarr reads it back, values and all
    reader = _DirectReader(tmp_path / "zarr")  # and the store's own reader reads zarr's files
    assert reader.attrs == attrs
    for name, array in arrays.items():
        for back in (group[name][...], reader.read(name)):
            np.testing.assert_array_equal(back, array)
            assert back.dtype == array.dtype and back.shape == array.shape and back.flags.writeable


def test_direct_reader_falls_back_to_zarr_and_refuses_bad_chunks(tmp_path):
    from pipeline.engine.store import CorruptArtifact, _DirectReader

    # an array in a form the direct writer never makes (two chunks): read through zarr
    group = zarr.open_group(str(tmp_path / "g"), mode="w", zarr_format=3)
    group.create_array("two_chunks", data=np.arange(10, dtype=np.int16), chunks=(5,))
    zarr.consolidate_metadata(str(tmp_path / "g"), zarr_format=3)
    np.testing.assert_array_equal(_DirectReader(tmp_path / "g").read("two_chunks"), np.arange(10, dtype=np.int16))
    store = Store(tmp_path / "s")
    store.prepare()
    store.write("scene", "k", StageOutput({"a": np.arange(50, dtype=np.float64)}, {}), {})
    chunk = store.path("scene", "k") / "a" / "c" / "0"
    chunk.write_bytes(chunk.read_bytes()[:-7])  # truncated
    with pytest.raises(CorruptArtifact, match="'a' is unreadable"):
        store.open("scene", "k")["a"]


def test_arrays_of_other_dtypes_go_through_zarr_and_big_endian_arrays_verify(tmp_path):
    store = Store(tmp_path / "s")
    store.prepare()
    big_endian = np.arange(4, dtype=">i4")
    store.write("scene", "k", StageOutput({"b": big_endian, "c": np.ones(2, np.complex64)}, {}), {})
    view = store.open("scene", "k")
    np.testing.assert_array_equal(view["b"], big_endian)
    np.testing.assert_array_equal(view["c"], np.ones(2, np.complex64))


def test_an_array_under_another_array_is_refused_before_anything_is_written(tmp_path):
    store = Store(tmp_path / "s")
    store.prepare()
    with pytest.raises(ValueError, match="'a/b' lies under another array"):
        store.write("scene", "k", StageOutput({"a": np.zeros(2), "a/b": np.ones(2)}, {}), {})
    assert not store.exists("scene", "k") and os.listdir(tmp_path / "s" / "scene") == []
