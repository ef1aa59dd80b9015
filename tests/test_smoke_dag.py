"""The smoke DAG end to end through the CLI, then an independent reading of its artifacts."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests import contract_checks as cc
from tests.conftest import in_process

ROOT = Path(__file__).resolve().parents[1]
STAGES = {"scene", "grasps", "ik", "prune", "plan_check", "reference", "render", "encode", "path", "train", "evaluate"}


def run_pipeline(run_dir: Path, store: Path, *overrides: str, check: bool = True,
                 default_executor: bool = False) -> subprocess.CompletedProcess:
    """The smoke DAG with overrides, its tasks in the pipeline process (tests/conftest.py in_process) unless
    `default_executor`: the run CI's smoke DAG is, with the default worker processes."""
    overrides = overrides if default_executor else tuple(in_process(overrides))
    cmd = [sys.executable, "-m", "pipeline", "+experiment=smoke", f"hydra.run.dir={run_dir}",
           f"store.root={store}", "progress=false", *overrides]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=900)
    if check and proc.returncode != 0:
        raise AssertionError(f"pipeline failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}")
    return proc


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    base = tmp_path_factory.mktemp("smoke")
    store = base / "store"
    run_pipeline(base / "run1", store, default_executor=True)
    return base, store, cc.load_manifest(base / "run1")


def test_manifest_covers_all_stages_with_metrics(smoke):
    _, store, manifest = smoke
    assert manifest["store"] == str(store)
    assert {t["stage"] for t in manifest["tasks"]} == STAGES
    assert all(t["status"] == "computed" for t in manifest["tasks"])
    assert manifest["preload_seconds"] >= 0  # stage modules imported before the first task
    for t in manifest["tasks"]:
        assert Path(t["path"]).is_absolute() and (Path(t["path"]) / "zarr.json").is_file()
        assert Path(t["path"]) == store / t["stage"] / t["key"]
        attrs = cc.open_group(t["path"]).attrs
        assert attrs["stage"] == t["stage"] and attrs["key"] == t["key"]
        assert isinstance(attrs["params"], dict) and isinstance(attrs["inputs"], dict)
    metrics = manifest["metrics"]
    assert 0.0 <= metrics["accuracy"] <= 1.0 and metrics["n_proposals"] > 0
    assert metrics["safety"] is None or 0.0 <= metrics["safety"] <= 1.0
    import torch

    job_log = (smoke[0] / "run1" / "__main__.log").read_text()  # Hydra's job log: epochs and the summary
    assert "train epoch 2/2: loss" in job_log and "val accuracy" in job_log
    assert "[smoke] accuracy" in job_log and "evaluate       1 computed" in job_log
    for stage in ("train", "evaluate"):  # the device and torch that made the model stages' artifacts
        [task] = cc.artifacts(manifest, stage)
        attrs = cc.open_group(task["path"]).attrs
        assert attrs["device"] == "cpu" and attrs["torch_version"] == torch.__version__


def test_rerun_is_all_cached_and_partial_changes_recompute_only_downstream(smoke):
    base, store, first = smoke
    run_pipeline(base / "run2", store, default_executor=True)
    again = cc.load_manifest(base / "run2")
    assert all(t["status"] == "cached" for t in again["tasks"])
    assert [t["key"] for t in again["tasks"]] == [t["key"] for t in first["tasks"]]
    assert again["metrics"] == first["metrics"]
    run_pipeline(base / "run3", store, "train.max_epochs=1")
    computed = {t["stage"] for t in cc.load_manifest(base / "run3")["tasks"] if t["status"] == "computed"}
    assert computed == {"train", "evaluate"}


def test_until_runs_a_stage_and_what_it_reads_only(smoke):
    base, store, first = smoke
    run_pipeline(base / "until", store, "until=[encode,reference]")
    cut = cc.load_manifest(base / "until")
    assert cut["metrics"] is None
    # the path channels are the default model's input, not labels: encode and reference do not read them
    assert {t["stage"] for t in cut["tasks"]} == STAGES - {"path", "train", "evaluate"}
    kept = [t["key"] for t in first["tasks"] if t["stage"] not in ("path", "train", "evaluate")]
    assert [t["key"] for t in cut["tasks"]] == kept and all(t["status"] == "cached" for t in cut["tasks"])


def test_benchmarks_reopen_a_stored_task_as_the_engine_ran_it(smoke):
    """benchmarks/stored_run.py hands a stage function the params and inputs a task ran with: plan_check run
    again on them gives the stored labels, so a benchmark that re-runs a stage measures the run's own work."""
    from benchmarks.stored_run import StoredRun
    from pipeline.engine.stage import RunContext
    from pipeline.stages import STAGES

    base, _, manifest = smoke
    run = StoredRun(base / "run1")
    test_rows = [t for t in manifest["tasks"] if t["stage"] == "plan_check" and t["role"] == "test"]
    assert [t["scene"] for t in run.rows("plan_check", role="test")] == sorted(t["scene"] for t in test_rows)
    task = run.tasks("plan_check", role="test", limit=1)[0]
    assert set(task.inputs) == {"scene", "grasps", "ik", "prune"}
    out = STAGES["plan_check"].fn(task.params, task.inputs, RunContext(device="cpu", num_threads=1))
    for name in ("reachable", "reason"):
        np.testing.assert_array_equal(out.arrays[name], np.asarray(task.artifact[name]))
    assert {t["role"] for t in run.rows("encode", role="val")} == {"val"}
    with pytest.raises(SystemExit, match="no 'nonesuch' tasks"):
        run.rows("nonesuch")
    with pytest.raises(SystemExit, match="manifest.json"):
        StoredRun(base / "no_such_run")


def test_the_depth_planner_baseline_scores_a_finished_run(smoke):
    """benchmarks/depth_planner_baseline.py checks a run's test labels against the depth image and prints its
    scores beside the run's model (here on one smoke test scene)."""
    base, _, _ = smoke
    proc = subprocess.run([sys.executable, "benchmarks/depth_planner_baseline.py", str(base / "run1"), "--scenes", "1",
                           "--thickness", "0.03", "--approach", "0.2"], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "| depth planner, thickness 0.03, approach 0.2" in proc.stdout
    assert "| depth path check, thickness 0.03, approach 0.2 |" in proc.stdout and "the run's model" in proc.stdout


def test_the_label_cost_floor_splits_a_scenes_label_seconds(smoke):
    """benchmarks/label_cost_floor.py times a run's ik, its checkers' builds apart from their tests, and plan_check's
    labels with the proposals tiled, the proof on and off; a bad --tile is refused before anything runs."""
    base, _, _ = smoke
    cmd = [sys.executable, "benchmarks/label_cost_floor.py", str(base / "run1"), "--scenes", "2", "--ik-batch", "2"]
    proc = subprocess.run([*cmd, "--tile", "1,2"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "2 scenes," in out and "2 scenes' goals in one call:" in out
    assert "the scene's exact checker +" in out and "the scene's fast checker +" in out
    tiled = [line for line in out.splitlines() if "plan_check's labels, proposals x" in line]
    assert len(tiled) == 2 and "x1 " in tiled[0] and "x2 " in tiled[1]
    assert all("with the continuous-time proof" in line and "without" in line for line in tiled)
    grasps_per_s = int(out.split(" s a scene = ")[1].split(" grasps/s")[0])
    assert grasps_per_s > 0
    proc = subprocess.run([*cmd, "--tile", "0"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode != 0 and "--tile '0'" in proc.stderr


def test_the_path_channel_probe_scores_settings_on_a_finished_run(smoke):
    """benchmarks/path_channel_probe.py recomputes the path channels of a run's scenes for each setting given and
    scores a small per-proposal MLP over them on the test scenes: one line a setting, accuracies in percent."""
    base, _, _ = smoke
    proc = subprocess.run([sys.executable, "benchmarks/path_channel_probe.py", str(base / "run1"), "2",
                           '{"clearance": true}', '{"clearance": true, "samples": 16}',
                           '{"clearance": true, "sphere_protrusion": 0.015}', '{"clearance": true, "hand_protrusion": 0.01}',
                           "--epochs", "1"], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    lines = [line for line in proc.stdout.splitlines() if "seeds 0 | 1:" in line]
    assert len(lines) == 4 and lines[1].startswith('{"clearance": true, "samples": 16}')
    # a tighter sphere fit, of every link or of the gripper's alone: more spheres than collision=fast's
    fits = dict(line.removeprefix("sphere fit ").split(": ") for line in proc.stdout.splitlines()
                if line.startswith("sphere fit "))
    default = int(fits["collision=fast default"].split()[0])
    assert int(fits["0.015"].split()[0]) > default and int(fits["default, hand 0.01"].split()[0]) > default
    values = [float(v) for line in lines for v in line.split("seeds 0 | 1: ")[1].replace("|", "/").split("/")
              if v.strip() != "nan"]
    assert values and all(0.0 <= v <= 100.0 for v in values)


def test_shared_errors_splits_the_errors_every_run_makes_by_reason(smoke):
    """benchmarks/shared_errors.py: the test grasps every run gets wrong, by label reason, with the path channels'
    smallest clearance. One run given twice shares every one of its errors."""
    base, _, first = smoke
    proc = subprocess.run([sys.executable, "benchmarks/shared_errors.py", str(base / "run1"), str(base / "run1")],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    head = proc.stdout.splitlines()[0]
    solved = int(head.split(" IK-solved")[0].split(", ")[-1])
    shared, right = int(head.split("wrong in all 2 runs: ")[1].split()[0]), int(head.split("right in all: ")[1])
    assert shared + right == solved  # the same predictions twice: each solved grasp is wrong in both or right in both
    assert proc.stdout.count("right in every run") >= 1
    proc = subprocess.run([sys.executable, "benchmarks/shared_errors.py", str(base / "run1"), str(base / "nonesuch")],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode != 0 and "nonesuch: no manifest.json" in proc.stderr


def test_ik_channels_alone_and_the_seeds_eight_channels(smoke):
    """`model.path_channels=false` retrains on the same labels with the IK channels only (8 + J + 1 inputs),
    evaluate reads the ik artifacts but no scene, and the predictor given a test scene's IK solutions
    reproduces evaluate's scores; with `model.ik_channels=false` too it is the seed's 8 channels, whose
    evaluate reads neither."""
    from components.learn.predictor import Proposals, ReachabilityPredictor

    base, store, first = smoke
    run_pipeline(base / "ik_channels", store, "model.path_channels=false")
    manifest = cc.load_manifest(base / "ik_channels")
    assert {t["stage"] for t in manifest["tasks"] if t["status"] == "computed"} == {"train", "evaluate"}
    train = cc.open_group(cc.artifacts(manifest, "train")[0]["path"])
    assert train.attrs["model"]["in_channels"] == 8 + 7 + 1 and "path_channels" not in train.attrs
    evaluate = cc.open_group(cc.artifacts(manifest, "evaluate")[0]["path"])
    assert any(name.startswith("ik@test/") for name in evaluate.attrs["inputs"])
    assert not any(name.startswith("scene@") for name in evaluate.attrs["inputs"])
    assert manifest["metrics"]["accuracy"] is not None
    assert cc.artifacts(first, "evaluate")[0]["key"] != cc.artifacts(manifest, "evaluate")[0]["key"]
    grasps, ik, render = (cc.by_scene(manifest, stage)[("test", 0)] for stage in ("grasps", "ik", "render"))
    q, ok = np.asarray(ik["q"]), np.asarray(ik["ok"], bool)
    proposals = Proposals(np.asarray(grasps["uv"]), np.asarray(grasps["theta"]), np.asarray(grasps["sigma"]),
                          np.asarray(grasps["normal"]), q, ok)
    predictor = ReachabilityPredictor.from_checkpoint(cc.artifacts(manifest, "train")[0]["path"])
    p = predictor.predict(np.asarray(render["depth"]), proposals)
    scene = np.asarray(evaluate["proposals/scene"])
    np.testing.assert_allclose(p, np.asarray(evaluate["proposals/p"])[scene == 0], atol=1e-5)

    run_pipeline(base / "seed_channels", store, "model.ik_channels=false", "model.path_channels=false")
    seed = cc.load_manifest(base / "seed_channels")
    assert cc.open_group(cc.artifacts(seed, "train")[0]["path"]).attrs["model"]["in_channels"] == 8
    inputs = cc.open_group(cc.artifacts(seed, "evaluate")[0]["path"]).attrs["inputs"]
    assert not any(name.startswith(("ik@", "scene@")) for name in inputs)


def test_the_default_model_reads_the_ik_and_path_channels(smoke):
    """The default model (fcn_pixel) takes the IK channels and the path channels (12 more, from each scene's
    depth, camera and robot: gap, shell and 3D clearance per quarter of the path) from the path stage's per-scene
    artifacts, the predictor (which computes them itself) given a test scene's camera and robot reproduces
    evaluate's scores (and without them says what it needs), and the path
    channels without the IK channels fail before any task."""
    from components.learn.predictor import Proposals, ReachabilityPredictor
    from components.world.camera import Camera

    base, store, manifest = smoke
    train = cc.open_group(cc.artifacts(manifest, "train")[0]["path"])
    assert train.attrs["model"]["in_channels"] == 8 + 7 + 1 + 12
    assert train.attrs["path_channels"]["segments"] == 4 and train.attrs["path_channels"]["clearance"] is True
    # the path stage's per-scene channels: train reads the train and val scenes', evaluate the test and val ones
    assert sum(name.startswith("path@train/") for name in train.attrs["inputs"]) == 6
    assert not any(name.startswith("scene@") for name in train.attrs["inputs"])
    evaluate = cc.open_group(cc.artifacts(manifest, "evaluate")[0]["path"])
    assert {name.split("/")[0] for name in evaluate.attrs["inputs"] if name.startswith("path@")} == {"path@test", "path@val"}
    paths = cc.by_scene(manifest, "path")
    assert len(paths) == 6 + 1 + 3
    # one row a proposal (grasps order), zero where IK found no goal
    channels = np.asarray(paths[("test", 0)]["channels"])
    solved = np.asarray(cc.by_scene(manifest, "ik")[("test", 0)]["ok"], bool)
    assert channels.shape == (len(solved), 12) and solved.any()
    assert not channels[~solved].any() and (np.abs(channels[solved]).sum(axis=1) > 0).all()
    grasps, ik, render, scene = (cc.by_scene(manifest, stage)[("test", 0)] for stage in ("grasps", "ik", "render", "scene"))
    proposals = Proposals(np.asarray(grasps["uv"]), np.asarray(grasps["theta"]), np.asarray(grasps["sigma"]),
                          np.asarray(grasps["normal"]), np.asarray(ik["q"]), np.asarray(ik["ok"], bool))
    predictor = ReachabilityPredictor.from_checkpoint(cc.artifacts(manifest, "train")[0]["path"])
    camera, robot = Camera.from_dict(scene.attrs["camera"]), dict(scene.attrs["robot"])
    p = predictor.predict(np.asarray(render["depth"]), proposals, camera, robot)
    scenes = np.asarray(evaluate["proposals/scene"])
    np.testing.assert_allclose(p, np.asarray(evaluate["proposals/p"])[scenes == 0], atol=1e-5)
    with pytest.raises(ValueError, match="model.path_channels"):
        predictor.predict(np.asarray(render["depth"]), proposals)
    # given the grasp poses instead of the IK solutions, the predictor solves them with the settings the train
    # artifact recorded, as the ik stage did (the pose's round trip through a quaternion moves its last bits)
    from scipy.spatial.transform import Rotation

    assert train.attrs["ik_solver"]["restarts"] == 8
    pose = np.asarray(grasps["pose"])
    posed = Proposals(proposals.uv, proposals.theta, proposals.sigma, proposals.normal,
                      pose=Proposals.from_table(dict(
                          zip("xyz", pose[:, :3, 3].T),
                          **dict(zip(("qx", "qy", "qz", "qw"), Rotation.from_matrix(pose[:, :3, :3]).as_quat().T)),
                          u=proposals.uv[:, 0], v=proposals.uv[:, 1], theta=proposals.theta, sigma=proposals.sigma,
                          nx=proposals.normal[:, 0], ny=proposals.normal[:, 1], nz=proposals.normal[:, 2])).pose)
    solved = predictor.solve_ik(posed, robot)
    assert (solved.ik_ok == proposals.ik_ok).mean() >= 0.98
    p_posed = predictor.predict(np.asarray(render["depth"]), posed, camera, robot)
    assert (np.abs(p_posed - p) < 0.01).mean() >= 0.95
    proc = run_pipeline(base / "path_alone", store, "model.ik_channels=false", check=False)
    assert proc.returncode != 0 and "model.path_channels needs model.ik_channels=true" in proc.stderr
    assert not (base / "path_alone" / "manifest.json").exists()


def test_scenes_are_physical(smoke):
    _, _, manifest = smoke
    for scene in cc.by_scene(manifest, "scene").values():
        cc.check_scene_physics(scene)
        assert len(scene.attrs["objects"]) == 3


def test_splits_are_disjoint(smoke):
    _, _, manifest = smoke
    roles = {(t["split"], t["scene"]): t["role"] for t in manifest["tasks"] if t["stage"] == "scene"}
    ids = {"train": set(), "val": set(), "test": set()}
    for (split, position), scene in cc.by_scene(manifest, "scene").items():
        role = roles[(split, position)]
        assert scene.attrs["role"] == role
        for obj in scene.attrs["objects"]:
            assert obj["split"] == split and obj["pool"] == role  # validation scenes: val-pool objects
            ids[role].add(obj["id"])
    assert ids["train"] and ids["val"] and ids["test"]
    assert not ids["train"] & ids["test"] and not ids["val"] & (ids["train"] | ids["test"])


def test_reference_labels_and_the_scene_dependent_subset(smoke):
    _, _, manifest = smoke
    references = [t for t in manifest["tasks"] if t["stage"] == "reference"]
    assert sorted({t["role"] for t in references}) == ["test", "val"]  # never for training scenes
    labels = cc.by_scene(manifest, "plan_check")
    n_dependent = n_total = 0
    for t in references:
        ref = cc.open_group(t["path"])
        label = labels[(t["split"], t["scene"])]
        reachable, reason = np.asarray(label["reachable"][...]), np.asarray(label["reason"][...])
        ref_reachable, ref_reason = np.asarray(ref["reachable"][...]), np.asarray(ref["reason"][...])
        assert ref_reachable.shape == reachable.shape and (ref_reachable == (ref_reason == 0)).all()
        assert ((ref_reason == 1) == (reason == 1)).all()  # the same IK solutions
        # fewer obstacles can only free a proposal (the object-alone scene is a subset of this one)
        assert not (reachable & ~ref_reachable).any()
        if t["role"] == "test":
            n_dependent += int((ref_reachable != reachable).sum())
            n_total += len(reachable)
    metrics = manifest["metrics"]
    assert metrics["scene_dependent"]["n_proposals"] == n_dependent
    assert sum(v["n"] for v in metrics["by_reason"].values()) == n_total == metrics["n_proposals"]
    assert metrics["oracle"]["accuracy"] == pytest.approx(1 - n_dependent / n_total)


def test_tuned_threshold_comes_from_the_validation_scenes_and_scores_the_test(smoke):
    _, _, manifest = smoke
    tuned = manifest["metrics"]["tuned"]
    (evaluate,) = [t for t in manifest["tasks"] if t["stage"] == "evaluate"]
    group = cc.open_group(evaluate["path"])
    p, reachable = np.asarray(group["proposals/p"][...]), np.asarray(group["proposals/reachable"][...])
    assert 0.0 <= tuned["validation_accuracy"] <= 1.0
    assert tuned["test_accuracy"] == pytest.approx(((p >= tuned["threshold"]) == reachable).mean())


def test_depth_matches_ray_casting_and_poses_follow_the_contract(smoke):
    _, _, manifest = smoke
    scenes, renders, grasps = (cc.by_scene(manifest, s) for s in ("scene", "render", "grasps"))
    n_checked = 0
    for where, scene in scenes.items():
        depth = np.asarray(renders[where]["depth"][...])
        ray_depth, cam_points = cc.raycast_depth(scene)
        both = (depth > 0) & (ray_depth > 0)
        assert ((depth > 0) == (ray_depth > 0)).mean() > 0.99
        assert np.median(np.abs(depth - ray_depth)[both]) < 1e-3
        g = grasps[where]
        uv = np.asarray(g["uv"][...])
        if len(uv) == 0:
            continue
        world_from_camera = np.asarray(scene.attrs["camera"]["world_from_camera"])
        poses = np.asarray(g["pose"][...])
        normals, theta, sigma = (np.asarray(g[k][...]) for k in ("normal", "theta", "sigma"))
        assert len({(int(u), int(v)) for u, v in uv}) == len(uv)
        np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-4)
        for i in range(0, len(uv), max(1, len(uv) // 20)):
            u, v = uv[i]
            expected = cc.contract_pose(cam_points[v, u], normals[i].astype(np.float64), theta[i], sigma[i],
                                        world_from_camera)
            np.testing.assert_allclose(poses[i], expected, atol=2e-4)
            n_checked += 1
    assert n_checked > 0


def test_ik_and_labels_agree_with_pybullet(smoke, tmp_path):
    _, _, manifest = smoke
    scenes, grasps, iks, labels = (cc.by_scene(manifest, s) for s in ("scene", "grasps", "ik", "plan_check"))
    agree = total = 0
    for where, scene in list(scenes.items())[:3]:
        objects, obstacle = cc.world_meshes(scene)
        robot = cc.PybulletRobot(scene.attrs["robot"], objects, obstacle, tmp_path)
        q_all, ok = np.asarray(iks[where]["q"][...]), np.asarray(iks[where]["ok"][...])
        poses = np.asarray(grasps[where]["pose"][...])
        reason = np.asarray(labels[where]["reason"][...])
        assert labels[where].attrs["planner"] == "snap"
        assert np.isnan(q_all[~ok]).all() and not np.isnan(q_all[ok]).any()
        assert ((reason == 1) == ~ok).all()
        q_start = np.asarray(scene.attrs["robot"]["q_start"])
        for i in np.flatnonzero(ok)[:: max(1, ok.sum() // 15)]:
            q = q_all[i]
            assert (q >= robot.limits[:, 0] - 1e-6).all() and (q <= robot.limits[:, 1] + 1e-6).all()
            tcp = robot.tcp_pose(q)
            assert np.linalg.norm(tcp[:3, 3] - poses[i][:3, 3]) <= 0.005 + 1e-4
            cos = (np.trace(tcp[:3, :3].T @ poses[i][:3, :3]) - 1) / 2
            assert np.arccos(np.clip(cos, -1, 1)) <= 0.05 + 1e-3
            if reason[i] in (0, 3):  # path-checked: compare with pybullet along the same waypoints
                step = labels[where].attrs["max_joint_step"]
                n = int(np.ceil(np.abs(q - q_start).max() / step)) + 1
                path = q_start[None] + np.linspace(0, 1, n)[:, None] * (q - q_start)[None]
                pyb_hit = any(robot.touches_world(w) for w in path)
                # pybullet sees world contacts only (its self-collision is off for this body)
                total += 1
                agree += (reason[i] == 3) == pyb_hit or (reason[i] == 3 and not pyb_hit)
        robot.close()
    assert total > 0
    assert agree / total >= 0.9


def test_report_is_generated_from_the_manifest(smoke, tmp_path):
    base, _, manifest = smoke
    out = tmp_path / "docs" / "results.md"
    proc = subprocess.run([sys.executable, "-m", "pipeline.report", str(base / "run1"), "--out", str(out)],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    text = out.read_text()
    row = next(line for line in text.splitlines() if line.startswith("| smoke |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[7] == f"{100 * manifest['metrics']['accuracy']:.1f}"  # the accuracy is the manifest's
    # one figure per row, its settings tagged in the name
    figures = tmp_path / "docs" / "img" / "results"
    assert len(list(figures.glob("prediction_smoke_fcn_pixel_cdrop_ik_path_none_6_*.png"))) == 1
    # a second report beside it gets its own figures folder, named after it: results.md's stay as they were
    before = {f.name: f.read_bytes() for f in figures.iterdir()}
    other = tmp_path / "docs" / "results_other.md"
    proc = subprocess.run([sys.executable, "-m", "pipeline.report", str(base / "run1"), "--out", str(other)],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert {f.name: f.read_bytes() for f in figures.iterdir()} == before
    assert "img/results_other/" in other.read_text() and (tmp_path / "docs" / "img" / "results_other").is_dir()
    missing = subprocess.run([sys.executable, "-m", "pipeline.report", str(tmp_path / "nothing")], cwd=ROOT,
                             capture_output=True, text=True, timeout=120)
    assert missing.returncode == 2 and "neither a manifest.json nor a folder" in missing.stderr


def test_artifacts_open_in_xarray_and_the_manifest_validates(smoke):
    import xarray as xr

    from tests.conftest import manifest_schema_errors

    base, store, manifest = smoke
    assert manifest_schema_errors(base / "run1" / "manifest.json") == []
    broken = json.loads((base / "run1" / "manifest.json").read_text())
    broken["tasks"][0]["status"] = "maybe"
    (base / "broken.json").write_text(json.dumps(broken))
    assert any("maybe" in e for e in manifest_schema_errors(base / "broken.json"))
    for task in manifest["tasks"]:
        tree = xr.open_datatree(task["path"], engine="zarr")  # every array has dimension names
        assert tree.attrs["key"] == task["key"]
    [grasps] = cc.artifacts(manifest, "grasps")[:1]
    ds = xr.open_zarr(grasps["path"])
    assert ds["pose"].dims == ("proposal", "row", "col") and ds["theta"].dims == ("proposal",)
    [encode] = cc.artifacts(manifest, "encode")[:1]
    assert xr.open_zarr(encode["path"])["x"].dims == ("channel", "v", "u")
