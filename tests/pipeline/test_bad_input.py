"""Bad input: each case gives a clear error naming the culprit, a non-zero exit, and leaves the store intact
(or, for a camera that sees no object, runs through and says so). No pickle in the store."""
from __future__ import annotations

import io
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pybullet_data
import pytest
import torch
import zarr

from pipeline.engine.store import Store
from tests.conftest import in_process
from tests.pipeline.test_faults import ROOT, manifest, n_artifacts, snapshot

PANDA = Path(pybullet_data.getDataPath()) / "franka_panda"
TINY = ["+experiment=smoke", "scene.n_train=1", "scene.n_val=1", "scene.n_test=1", "progress=false"]


def pipeline(run_dir: Path, store: Path | str, *overrides: str, base=TINY) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "pipeline", *base, f"hydra.run.dir={run_dir}", f"store.root={store}",
           *in_process(overrides)]  # tasks in-process unless the test sets the executor (tests/conftest.py)
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=150)


def untouched_store(tmp_path: Path) -> Path:
    store = tmp_path / "store"
    store.mkdir()
    (store / "keep.txt").write_text("untouched")
    return store


def assert_refused_before_any_task(tmp_path: Path, proc, message: str) -> None:
    assert proc.returncode != 0
    assert message in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr
    store = tmp_path / "store"
    assert sorted(p.name for p in store.iterdir()) == ["keep.txt"], "a task ran or the store was touched"
    assert (store / "keep.txt").read_text() == "untouched"
    assert not (tmp_path / "run" / "manifest.json").exists()


# ---------------------------------------------------------------- the robot


def test_missing_urdf_fails_before_any_task(tmp_path):
    untouched_store(tmp_path)
    proc = pipeline(tmp_path / "run", tmp_path / "store", "robot.urdf=/nonexistent.urdf")
    assert_refused_before_any_task(tmp_path, proc, "robot.urdf='/nonexistent.urdf': URDF file not found")


@pytest.mark.parametrize("content, message", [
    (b"v 0 0 0\nv 1 0\nf 1 2 x\n\x00\x01", "is unreadable"),
    (b"", "is corrupt: 0 vertices, 0 faces"),
])
def test_corrupt_robot_collision_mesh_is_named(tmp_path, content, message):
    robot = tmp_path / "franka_panda"
    shutil.copytree(PANDA, robot)
    (robot / "meshes" / "collision" / "link3.obj").write_bytes(content)
    untouched_store(tmp_path)
    proc = pipeline(tmp_path / "run", tmp_path / "store", f"robot.urdf={robot / 'panda.urdf'}")
    assert_refused_before_any_task(tmp_path, proc, "collision mesh of link 'panda_link3'")
    assert message in proc.stderr and "link3.obj" in proc.stderr


def test_malformed_urdf_is_named(tmp_path):
    robot = tmp_path / "franka_panda"
    shutil.copytree(PANDA, robot)
    text = (robot / "panda.urdf").read_text()
    (robot / "panda.urdf").write_text(text[: len(text) // 2])
    untouched_store(tmp_path)
    proc = pipeline(tmp_path / "run", tmp_path / "store", f"robot.urdf={robot / 'panda.urdf'}")
    assert_refused_before_any_task(tmp_path, proc, f"robot.urdf='{robot / 'panda.urdf'}': ParseError")


# ---------------------------------------------------------------- a corpus mesh


def test_corrupt_corpus_mesh_is_named_and_nothing_is_written(tmp_path):
    from tests.components.corpus.mesh_folders import make_3dnet

    corpus = make_3dnet(tmp_path / "3dnet")
    bad = corpus / "mug" / "zz_broken.ply"
    bad.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\n1 2\nxx\n")
    store = untouched_store(tmp_path)
    proc = pipeline(tmp_path / "run", store, "corpus=3dnet", f"corpus.root={corpus}")
    assert proc.returncode != 0
    assert f"{bad}: unreadable mesh" in proc.stderr and "stage 'scene'" in proc.stderr
    assert n_artifacts(store) == 0 and not list(store.glob("*/.tmp-*"))
    assert (store / "keep.txt").read_text() == "untouched"
    assert not (tmp_path / "run" / "manifest.json").exists()


# ---------------------------------------------------------------- config values and the store root


INVALID = [
    (["executor.n_workers=0"], "executor.n_workers=0: must be a positive integer"),
    (["store.clean_tmp_after_s=-1"], "store.clean_tmp_after_s=-1"),
    (["executor=distributed", "executor.address=localhost:8786"], "executor.address='localhost:8786'"),
    (["executor=distributed", "executor.train_resources={GPU:0}"], "executor.train_resources={'GPU': 0}"),
    (["executor=distributed", "executor.train_device=tpu"], "executor.train_device='tpu'"),
    (["executor=distributed", "executor.task_threads=0"], "executor.task_threads=0"),
    (["executor=processes", "store.root=memory://reachfcn-test"], "a memory:// store lives in one process"),
    (["store.root=nosuchfs://bucket/store"], "fsspec cannot open nosuchfs:// URLs"),
    (["robot.urdf=/nonexistent.urdf"], "robot.urdf='/nonexistent.urdf': URDF file not found"),
]


@pytest.mark.parametrize("overrides, message", INVALID)
def test_invalid_values_are_named_before_any_task(tmp_path, overrides, message):
    """In-process (fast): pipeline.__main__.run raises ConfigError before it touches the store."""
    import pipeline.stages  # noqa: F401
    from pipeline.__main__ import run
    from pipeline.validate import ConfigError
    from tests.conftest import compose_config

    store = untouched_store(tmp_path)
    root = [o for o in overrides if o.startswith("store.root=")]
    config = compose_config([*TINY, *[o for o in overrides if not o.startswith("store.root=")]],
                            store_root=root[0].split("=", 1)[1] if root else str(store))
    with pytest.raises(ConfigError) as caught:
        run(config, tmp_path / "run")
    assert message in str(caught.value)
    assert sorted(p.name for p in store.iterdir()) == ["keep.txt"]
    assert not (tmp_path / "run").exists()


# Values of the wrong kind and unknown keys: the typed schema (pipeline/schema.py) refuses them where Hydra
# composes the config, before the run is even prepared.
WRONG_KIND = [
    ("store.verify=maybe", "full_key: store.verify", "is not a valid bool"),
    ("grasps.n_theta=abc", "full_key: grasps.n_theta", "Integer"),
    ("environment.table.top_z=high", "full_key: environment.table.top_z", "Union[int, float]"),
    ("noise=kinect noise.window_px=9.5", "full_key: noise.window_px", "Integer"),
    ("grasps.openning=0.1", "full_key: grasps.openning", "Key 'openning' not in 'GraspsSchema'"),
]


@pytest.mark.parametrize("override, key, kind", WRONG_KIND)
def test_wrong_kinds_and_unknown_keys_are_refused_where_the_config_is_composed(override, key, kind):
    from hydra.errors import ConfigCompositionException

    from tests.conftest import compose_config

    with pytest.raises(ConfigCompositionException) as caught:
        compose_config([*TINY, *override.split()])
    text = f"{caught.value} {caught.value.__cause__}"
    assert key in text and kind in text, text


def test_a_wrong_kind_exits_non_zero_from_the_cli(tmp_path):
    untouched_store(tmp_path)
    proc = pipeline(tmp_path / "run", tmp_path / "store", "store.verify=maybe")
    assert proc.returncode != 0 and "full_key: store.verify" in proc.stderr, proc.stderr
    assert sorted(p.name for p in (tmp_path / "store").iterdir()) == ["keep.txt"]
    assert not (tmp_path / "run" / "manifest.json").exists()


@pytest.mark.parametrize("overrides, message", [INVALID[2], INVALID[6]])
def test_invalid_values_exit_non_zero_from_the_cli(tmp_path, overrides, message):
    untouched_store(tmp_path)
    root = [o for o in overrides if o.startswith("store.root=")]
    proc = pipeline(tmp_path / "run", root[0].split("=", 1)[1] if root else tmp_path / "store",
                    *[o for o in overrides if not o.startswith("store.root=")])
    assert_refused_before_any_task(tmp_path, proc, message)


def test_unwritable_store_is_named(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    proc = pipeline(tmp_path / "run", blocker / "store", base=TINY)
    assert proc.returncode != 0
    assert f"store.root='{blocker / 'store'}' is not writable" in proc.stderr
    assert blocker.read_text() == "not a folder"
    assert not (tmp_path / "run" / "manifest.json").exists()


# ---------------------------------------------------------------- stores of another version


def test_store_of_another_format_is_refused(tmp_path):
    store = untouched_store(tmp_path)
    (store / ".reachfcn-store.json").write_text(json.dumps({"store_format": 0}))
    proc = pipeline(tmp_path / "run", store)
    assert proc.returncode == 2
    assert f"store.root='{store}' holds a store of format 0" in proc.stderr
    assert sorted(p.name for p in store.iterdir()) == [".reachfcn-store.json", "keep.txt"]
    assert json.loads((store / ".reachfcn-store.json").read_text()) == {"store_format": 0}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    base = tmp_path_factory.mktemp("tiny")
    proc = pipeline(base / "run", base / "store")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return base / "store", manifest(base / "run")


def test_artifact_of_another_format_is_refused(tmp_path, tiny):
    ref_store, first = tiny
    store = tmp_path / "store"
    shutil.copytree(ref_store, store)
    scene = next(t for t in first["tasks"] if t["stage"] == "scene")
    meta = store / "scene" / scene["key"] / "zarr.json"
    data = json.loads(meta.read_text())
    data["attributes"]["store_format"] = 999
    meta.write_text(json.dumps(data))
    before = snapshot(store)
    proc = pipeline(tmp_path / "run", store)
    assert proc.returncode == 2
    assert f"artifact {store / 'scene' / scene['key']} was written with store format 999" in proc.stderr
    assert "use a new store.root or delete it" in proc.stderr
    assert snapshot(store) == before, proc.stderr
    assert not list((store / "scene").glob(".corrupt-*")), "a foreign artifact is not corrupt: keep it"


# ---------------------------------------------------------------- no pickle

NUMERIC = {"bool", "int8", "int16", "int32", "int64", "uint8", "uint16", "uint32", "uint64", "float32", "float64"}


def test_no_pickle_in_the_store(tiny):
    store, first = tiny
    arrays = 0
    for meta in store.rglob("zarr.json"):
        node = json.loads(meta.read_text())
        text = meta.read_text().lower()
        assert "pickle" not in text, meta
        if node["node_type"] == "array":
            arrays += 1
            assert node["data_type"] in NUMERIC, (meta, node["data_type"])
            assert all(c["name"] in ("bytes", "zstd", "crc32c", "transpose", "blosc", "gzip") for c in node["codecs"])
    assert arrays > 0


def test_weights_are_a_safetensors_file_loaded_without_unpickling(tiny, monkeypatch):
    from safetensors.numpy import load

    from components.learn import train as train_module

    store, first = tiny
    task = next(t for t in first["tasks"] if t["stage"] == "train")
    group = zarr.open_group(str(store / "train" / task["key"]), mode="r")
    assert group.attrs["checkpoint_format"] == "safetensors"
    blob = np.asarray(group["checkpoint"][...]).tobytes()
    state = load(blob)  # any safetensors reader: no torch, no pickle
    assert state and all(isinstance(v, np.ndarray) for v in state.values())
    calls = []
    monkeypatch.setattr(torch, "load", lambda *a, **k: calls.append(k) or pytest.fail("torch.load was called"))
    loaded = train_module.load_state_dict_bytes(blob)
    assert calls == [] and loaded.keys() == state.keys()


class _Payload:
    def __reduce__(self):
        return (print, ("this must never run",))


def test_a_checkpoint_holding_code_is_refused():
    from components.learn.train import load_state_dict_bytes

    buffer = io.BytesIO()
    torch.save({"w": torch.zeros(2), "evil": _Payload()}, buffer)
    with pytest.raises(Exception, match="(?i)weights only|unsupported|not an allowed"):
        load_state_dict_bytes(buffer.getvalue())


# ---------------------------------------------------------------- a camera that sees no object

SKY = "camera.target=[2.5,0.0,3.0]"  # from the default eye (1.35, 0, 0.75): up and away from the table


def test_camera_that_sees_no_object_runs_through_and_says_so(tmp_path):
    store = tmp_path / "store"
    proc = pipeline(tmp_path / "run", store, SKY)
    assert proc.returncode == 0, proc.stderr
    m = manifest(tmp_path / "run")
    assert m["metrics"]["n_proposals"] == 0 and m["metrics"]["accuracy"] is None
    assert re.search(r"0 grasp proposals in all \d+ train scenes", proc.stderr)
    assert "0 grasp proposals in all 1 test scenes" in proc.stderr
    assert "accuracy n/a" in proc.stdout
    # Decision: train does not refuse an empty training set (a sweep row that sees nothing must not stop
    # the sweep); it trains on nothing, says so above, and records n_proposals = 0.
    train = next(t for t in m["tasks"] if t["stage"] == "train")
    assert Store(store).open("train", train["key"]).attrs["n_proposals"] == 0
    assert all(Store(store).problems(t["stage"], t["key"], full=True) == [] for t in m["tasks"])
