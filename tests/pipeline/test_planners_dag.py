"""The four label planners through the CLI on the smoke DAG, and the engine's optional inputs."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import pipeline.stages  # noqa: F401
from pipeline.layout import build_tasks
from pipeline.engine.graph import per_item_order
from pipeline.engine.stage import Stage
from pipeline.stages import STAGES
from tests import contract_checks as cc
from tests.conftest import compose_config, in_process

ROOT = Path(__file__).resolve().parents[2]
SMALL = ["scene.n_train=3", "scene.n_val=0", "scene.n_test=2", "train.max_epochs=1"]
PLANNERS = ["snap", "ik_any_free", "snap_multi", "depth_snap"]


def _tasks(*overrides):
    return build_tasks(compose_config(["+experiment=smoke", *SMALL, *overrides]))


def test_optional_inputs_follow_the_planner():
    snap = [t for t in _tasks() if t.stage == "plan_check"]
    depth = [t for t in _tasks("planner=depth_snap") if t.stage == "plan_check"]
    assert all(set(t.inputs) == {"scene", "grasps", "ik", "prune"} for t in snap)
    assert all(set(t.inputs) == {"scene", "grasps", "ik", "render"} for t in depth)
    # depth_snap labels follow the (noisy) render; snap labels do not
    def keys(*o):
        return {(t.labels["split"], t.labels["scene"]): t.key for t in _tasks(*o) if t.stage == "plan_check"}
    assert keys("render=raycast") == keys()
    assert keys("planner=depth_snap", "render=raycast") != keys("planner=depth_snap")
    # a stage reading a later-registered stage is ordered after it, whatever the predicate says
    order = [s.name for s in per_item_order([s for s in STAGES.values() if s.per_item])]
    assert order.index("render") < order.index("plan_check") < order.index("encode")
    fake = [Stage("a", "1", (), (), None), Stage("b", "1", (), ("a",), None, True, (("c", lambda p: True),)),
            Stage("c", "1", (), ("a",), None)]
    assert [s.name for s in per_item_order(fake)] == ["a", "c", "b"]
    assert Stage("x", "1", (), ("a",), None, True, (("b", lambda p: p["on"]),)).active_inputs({"on": False}) == ("a",)


def test_unknown_planner_is_refused():
    from pipeline.stages import plan_check_stage

    with pytest.raises(ValueError, match="not one of snap, ik_any_free, snap_multi, depth_snap"):
        plan_check_stage({"planner": {"name": "rrt"}, "collision": {"name": "fast"}, "ik": {}}, {"scene": None, "ik": None}, None)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("planners")
    store = base / "store"
    out = {}
    for planner in PLANNERS:
        cmd = [sys.executable, "-m", "pipeline", "+experiment=smoke", f"hydra.run.dir={base / planner}",
               f"store.root={store}", "progress=false", f"planner={planner}",
               *in_process([*SMALL, "until=[encode,reference]"])]  # the labels and what reads them: no training here
        proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=900)
        assert proc.returncode == 0, f"{planner}:\n{proc.stdout}\n{proc.stderr}"
        out[planner] = cc.load_manifest(base / planner)
    return out


def test_every_planner_labels_the_smoke_dag(runs):
    labels = {}
    for planner, manifest in runs.items():
        checks = cc.by_scene(manifest, "plan_check")
        assert len(checks) == 5
        for where, group in checks.items():
            attrs = group.attrs
            assert attrs["planner"] == planner and attrs["params"]["planner"]["name"] == planner
            reason = np.asarray(group["reason"][...])
            reachable = np.asarray(group["reachable"][...])
            first = np.asarray(group["first_collision"][...])
            assert set(np.unique(reason)) <= {0, 1, 2, 3} and ((reason == 0) == reachable).all()
            assert ((first >= 0) == (reason == 3)).all()
            assert attrs["label_noise"] is None or 0.0 <= attrs["label_noise"] <= 1.0
            labels[(planner, where)] = reason
            if planner == "depth_snap":
                assert set(attrs["inputs"]) == {"scene", "grasps", "ik", "render"}
            else:
                assert "prune" in attrs["inputs"] and "render" not in attrs["inputs"]
        computed = {t["stage"] for t in manifest["tasks"] if t["status"] == "computed"}
        if planner != "snap":  # upstream artifacts are shared: only the labels and what follows recompute
            assert computed <= {"plan_check", "reference", "encode"}
    for (planner, where), reason in labels.items():
        snap = labels[("snap", where)]
        assert ((reason == 1) <= (snap == 1)).all()  # more IK candidates: never fewer solutions
        if planner in ("ik_any_free", "snap_multi"):
            assert ((snap == 0) <= (reason == 0)).all()  # snap's own solution is one of the candidates
