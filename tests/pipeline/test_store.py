import os

import numpy as np
import pytest
import zarr

from pipeline.stage import StageOutput
from pipeline.store import Store, StoreError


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
