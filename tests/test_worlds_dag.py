"""The new worlds end to end at smoke size: box_mugs, and corpus=3dnet on a tiny folder of pybullet_data meshes."""
from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tests import contract_checks as cc
from tests.conftest import in_process

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "components" / "corpus"))
from mesh_folders import make_3dnet  # noqa: E402

STAGES = {"scene", "grasps", "ik", "prune", "plan_check", "reference", "render", "encode", "path", "train", "evaluate"}
SMALL = ["train.max_epochs=1", "model.width=0.0625", "grasps.max_proposals=200", "progress=false"]


def run(run_dir: Path, store: Path, *overrides: str) -> dict:
    cmd = [sys.executable, "-m", "pipeline", *in_process([*overrides, *SMALL]), f"hydra.run.dir={run_dir}",
           f"store.root={store}"]
    start = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f"pipeline failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}"
    manifest = cc.load_manifest(run_dir)
    manifest["wall_seconds"] = time.perf_counter() - start
    return manifest


def test_box_mugs_runs_and_its_scenes_are_inside_the_box(tmp_path):
    manifest = run(tmp_path / "run", tmp_path / "store", "+experiment=box_mugs", "scene.n_train=4", "scene.n_val=0", "scene.n_test=2",
                   "camera.width=64", "camera.height=48")
    assert {t["stage"] for t in manifest["tasks"]} == STAGES
    assert manifest["metrics"]["n_proposals"] > 0
    scenes = cc.by_scene(manifest, "scene")
    assert len(scenes) == 6
    for scene in scenes.values():
        assert scene.attrs["environment"] == "box" and len(scene.attrs["objects"]) == 3
        cc.check_box_scene(scene, clearance=scene.attrs["params"]["environment"]["clearance"])
        cc.check_scene_physics(scene)  # watertight objects, pairwise free
    # the renders see the box's interior: depth over the box differs from the bare table's
    renders = cc.by_scene(manifest, "render")
    for where, scene in scenes.items():
        depth = np.asarray(renders[where]["depth"][...])
        ray_depth, _ = cc.raycast_depth(scene)
        assert ((depth > 0) == (ray_depth > 0)).mean() > 0.99


def test_3dnet_folder_runs_the_smoke_dag(tmp_path):
    root = make_3dnet(tmp_path / "3dnet")
    manifest = run(tmp_path / "run", tmp_path / "store", "+experiment=smoke", "corpus=3dnet", f"corpus.root={root}",
                   "scene.n_train=2", "scene.n_val=0", "scene.n_test=1", "camera.width=48", "camera.height=36")
    assert {t["stage"] for t in manifest["tasks"]} == STAGES
    scenes = cc.by_scene(manifest, "scene")
    classes = {p.name for p in root.iterdir()}
    for (split, _), scene in scenes.items():
        assert scene.attrs["corpus_skipped"] == []
        for obj in scene.attrs["objects"]:
            assert obj["class"] in classes and obj["split"] == split
        cc.check_scene_physics(scene)
