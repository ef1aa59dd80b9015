"""Bad configs stop before any task runs, with a message naming the culprit, and leave the store intact."""
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import in_process

ROOT = Path(__file__).resolve().parents[2]


def _run(tmp_path, *overrides):
    store = tmp_path / "store"
    store.mkdir()
    (store / "keep.txt").write_text("untouched")
    proc = subprocess.run([sys.executable, "-m", "pipeline", "+experiment=smoke", f"hydra.run.dir={tmp_path / 'run'}",
                           f"store.root={store}", *overrides], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert sorted(p.name for p in store.iterdir()) == ["keep.txt"], "a task ran or the store was touched"
    assert not (tmp_path / "run" / "manifest.json").exists()
    return proc


@pytest.mark.parametrize("override, message", [
    ("scene.n_objects=0", "scene.n_objects=0: must be a positive integer"),
    ("camera.width=0", "camera.width=0: must be a positive integer"),
    ("camera.height=-4", "camera.height=-4: must be a positive integer"),
    ("scene.n_train=0", "scene.n_train=0"),
    ("grasps.max_proposals=0", "grasps.max_proposals=0"),
    ("device=tpu", "device='tpu'"),
    ("device=cuda:x", "device='cuda:x': must be 'cpu', 'cuda' or 'cuda:N'"),
    ("+executor.train_device=cuda:one", "executor.train_device='cuda:one': must be"),
    ("model.path_samples=30", "model.path_samples must be a positive multiple of 4 (the path's 4 parts), got 30"),
    ("+model.path_footprint=maybe", "model.path_footprint must be one of none, all, arm, got 'maybe'"),
    ("+model.path_hole_window=8", "model.path_hole_window must be 0 (off) or an odd number of pixels, got 8"),
    ("+model.path_hand_protrusion=0.2", "model.path_hand_protrusion must be 0 (off) or metres in (0, 0.05], got 0.2"),
    ("model.path_clearance=maybe", "Value 'maybe' is not a valid bool (type str)\n    full_key: model.path_clearance"),
    ("model.path_points=maybe", "Value 'maybe' is not a valid bool (type str)\n    full_key: model.path_points"),
    ("noise=kinect noise.sensor_width_px=100", "noise.sensor_width_px: must be 0 or a multiple of camera.width (64), "
                                               "got 100"),
    ("until=enocde", "until: 'enocde' is no stage of this run (its stages: scene, "),
    # the environment is built (validate_environment) once planning finds something to compute: still before any task
    ("environment.table.thickness=-0.1", "environment.table.thickness must be positive, got -0.1"),
    ("environment=mixed +environment.parts.extra=5", "environment.parts.extra=5: must be a mapping"),  # before planning
])
def test_invalid_values_are_named(tmp_path, override, message):
    proc = _run(tmp_path, *override.split())
    assert proc.returncode != 0
    assert message in proc.stderr


def test_unknown_group_option_is_named(tmp_path):
    proc = _run(tmp_path, "corpus=teapots")
    assert proc.returncode != 0
    assert "corpus/teapots" in proc.stderr


def test_a_failing_sweep_row_is_recorded_and_the_others_run(tmp_path):
    import json

    sweep = tmp_path / "sweep"
    proc = subprocess.run(
        [sys.executable, "-m", "pipeline", "-m", *in_process(["+experiment=smoke", "scene.n_objects=-1,3",
         "scene.n_train=1", "scene.n_val=1", "scene.n_test=1", "train.max_epochs=1", f"store.root={tmp_path / 'store'}",
         f"hydra.sweep.dir={sweep}", "progress=false"])], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 1, proc.stderr[-2000:]
    summary = json.loads((sweep / "sweep_summary.json").read_text())
    assert (summary["n_rows"], summary["n_ok"], summary["n_failed"]) == (2, 1, 1)
    [failed] = summary["failed"]
    assert failed["num"] == 0 and "scene.n_objects=-1" in failed["overrides"]
    assert failed["exit_status"] == 2 and "scene.n_objects=-1: must be a positive integer" in failed["error"]
    assert failed["config"]["scene"]["n_objects"] == -1
    assert "failed row 0" in proc.stderr and "scene.n_objects=-1" in proc.stderr
    # the second row ran to the end: its manifest holds its metrics
    manifest = json.loads((sweep / "1" / "manifest.json").read_text())
    assert manifest["metrics"]["n_proposals"] > 0
    assert json.loads((sweep / "1" / "row.json").read_text())["status"] == "ok"
