"""Bad configs stop before any task runs, with a message naming the culprit, and leave the store intact."""
import subprocess
import sys
from pathlib import Path

import pytest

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
])
def test_invalid_values_are_named(tmp_path, override, message):
    proc = _run(tmp_path, override)
    assert proc.returncode != 0
    assert message in proc.stderr


def test_unknown_group_option_is_named(tmp_path):
    proc = _run(tmp_path, "corpus=teapots")
    assert proc.returncode != 0
    assert "corpus/teapots" in proc.stderr
