"""The disk cache of per-robot precomputations: round trips, damaged files, and equal results."""
import numpy as np
import pytest

from components import disk_cache


@pytest.fixture
def cache_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("REACHFCN_CACHE", str(tmp_path))
    return tmp_path


def test_arrays_and_json_round_trip(cache_dir):
    key = ("robot", 0.04, (1, 2))
    assert disk_cache.load_arrays("thing-v1", key) is None
    disk_cache.store_arrays("thing-v1", key, {"a": np.arange(5.0), "b": np.float64(2.5)})
    out = disk_cache.load_arrays("thing-v1", key)
    assert np.array_equal(out["a"], np.arange(5.0)) and float(out["b"]) == 2.5
    assert disk_cache.load_arrays("thing-v2", key) is None  # the version tag is part of the key
    disk_cache.store_json("other-v1", key, {"x": [1, 2]})
    assert disk_cache.load_json("other-v1", key) == {"x": [1, 2]}
    assert not list(cache_dir.rglob(".tmp-*"))  # nothing half-written left behind


def test_damaged_files_are_ignored(cache_dir):
    key = ("k",)
    disk_cache.store_arrays("thing-v1", key, {"a": np.zeros(3)})
    path = disk_cache.cache_file("thing-v1", key, ".npz")
    with open(path, "wb") as f:
        f.write(b"not an npz")
    assert disk_cache.load_arrays("thing-v1", key) is None
    disk_cache.store_json("j-v1", key, [1])
    with open(disk_cache.cache_file("j-v1", key, ".json"), "w") as f:
        f.write("{truncated")
    assert disk_cache.load_json("j-v1", key) is None


def test_off_disables_it(monkeypatch):
    monkeypatch.setenv("REACHFCN_CACHE", "off")
    assert disk_cache.cache_file("thing-v1", ("k",), ".npz") is None
    disk_cache.store_arrays("thing-v1", ("k",), {"a": np.zeros(1)})  # a no-op
    assert disk_cache.load_arrays("thing-v1", ("k",)) is None


def test_self_pairs_and_pair_tables_from_disk_equal_computed(cache_dir, monkeypatch):
    from components.collision import fast, self_collision
    from components.collision.fast import FastCollisionChecker
    from components.robot.model import RobotModel, RobotSpec
    from components.robot.presets import panda_config

    from components.resources import Memo

    monkeypatch.setattr(self_collision, "_CACHE", {})
    monkeypatch.setattr(fast, "_TABLES", {})
    monkeypatch.setattr(fast, "_TABLE_TENSORS", Memo("pair-table-tensors"))
    model = RobotModel(RobotSpec.from_config(panda_config()))
    computed = FastCollisionChecker(model, [])
    assert list(cache_dir.glob("self-pairs/*.json")) and list(cache_dir.glob("pair-tables/*.npz"))
    monkeypatch.setattr(self_collision, "_CACHE", {})  # a new process: memory empty, disk filled
    monkeypatch.setattr(fast, "_TABLES", {})
    monkeypatch.setattr(fast, "_TABLE_TENSORS", Memo("pair-table-tensors"))
    loaded = FastCollisionChecker(model, [])
    assert loaded.exact.self_pairs.checked == computed.exact.self_pairs.checked
    assert loaded.exact.self_pairs.always == computed.exact.self_pairs.always
    assert loaded.exact.self_pairs.counts == computed.exact.self_pairs.counts
    assert len(loaded._tables) == len(computed._tables) > 0
    for a, b in zip(loaded._tables, computed._tables):
        assert a[0] == b[0] and a[1] == b[1]
        for x, y in zip(a[2:], b[2:]):
            assert np.array_equal(x.numpy(), y.numpy())
