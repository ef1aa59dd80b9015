"""Multirun sweeps: rows one after another, or (sweep_rows=shared) all rows in one graph over one store."""
import json
import subprocess
import sys

from tests.conftest import in_process
from tests.pipeline.test_faults import ROOT, snapshot

ROWS = ["+experiment=smoke", "baseline=none,blind", "scene.n_train=2", "scene.n_val=1", "scene.n_test=1",
        "train.max_epochs=1", "progress=false"]


def sweep(tmp_path, name, *extra):
    proc = subprocess.run([sys.executable, "-m", "pipeline", "-m", *in_process([*ROWS, *extra]),
                           f"store.root={tmp_path / name / 'store'}", f"hydra.sweep.dir={tmp_path / name / 'sweep'}"],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    return proc, [json.loads((tmp_path / name / "sweep" / str(i) / "manifest.json").read_text())
                  for i in range(2) if (tmp_path / name / "sweep" / str(i) / "manifest.json").exists()]


def test_shared_rows_compute_shared_artifacts_once_in_one_graph(tmp_path):
    proc, (full, blind) = sweep(tmp_path, "shared", "sweep_rows=shared")
    assert proc.returncode == 0, proc.stderr[-3000:]
    # one graph ran both rows: the same graph seconds and its size in both manifests
    assert full["shared_graph"] == blind["shared_graph"] and full["shared_graph"]["rows"] == 2
    assert full["seconds"] == blind["seconds"]
    computed = [(t["stage"], t["key"]) for m in (full, blind) for t in m["tasks"] if t["status"] == "computed"]
    assert len(computed) == len(set(computed)), "an artifact was computed twice"
    shared = {(t["stage"], t["key"]) for t in full["tasks"]} & {(t["stage"], t["key"]) for t in blind["tasks"]}
    assert {s for s, _ in shared} >= {"scene", "grasps", "ik", "prune", "plan_check", "render", "encode"}
    assert all(t["status"] == "cached" and t["computed_by_row"] == 0
               for t in blind["tasks"] if (t["stage"], t["key"]) in shared)
    trains = [t for m in (full, blind) for t in m["tasks"] if t["stage"] == "train"]
    assert len({t["key"] for t in trains}) == 2 and all(t["status"] == "computed" for t in trains)
    assert full["metrics"] and blind["metrics"]
    # the same artifacts, byte for byte, as the rows run one after another
    sequential, manifests = sweep(tmp_path, "sequential")
    assert sequential.returncode == 0, sequential.stderr[-3000:]
    assert snapshot(tmp_path / "shared" / "store") == snapshot(tmp_path / "sequential" / "store")
    assert [m["metrics"] for m in manifests] == [full["metrics"], blind["metrics"]]


def test_a_failing_row_of_a_shared_sweep_leaves_the_others(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "pipeline", "-m", "+experiment=smoke", "scene.n_objects=-1,3",
                           "scene.n_train=1", "scene.n_val=1", "scene.n_test=1", "train.max_epochs=1",
                           "sweep_rows=shared", "progress=false", f"store.root={tmp_path / 'store'}",
                           f"hydra.sweep.dir={tmp_path / 'sweep'}"], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 1
    summary = json.loads((tmp_path / "sweep" / "sweep_summary.json").read_text())
    assert (summary["n_ok"], summary["n_failed"]) == (1, 1) and summary["failed"][0]["num"] == 0
    assert json.loads((tmp_path / "sweep" / "1" / "manifest.json").read_text())["metrics"]["n_proposals"] > 0
