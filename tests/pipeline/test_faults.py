"""Faults with real processes on loopback: a killed pipeline, a killed worker, two runs on one store, a
corrupt artifact. Every result is compared byte for byte with one uninterrupted run's store (all files
except dot-named ones: temp leftovers, quarantined artifacts, the store's format marker)."""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from pipeline.engine.store import Store
from tests.conftest import in_process

ROOT = Path(__file__).resolve().parents[2]
SMALL = ["+experiment=smoke", "scene.n_train=2", "scene.n_val=1", "scene.n_test=1", "progress=false"]
TIMEOUT = 150  # seconds, for any one pipeline process (each runs in ~15 s on 2 idle cores)


def command(run_dir: Path, store: Path | str, *overrides: str) -> list[str]:
    """Tasks in the pipeline process unless the overrides choose an executor (tests/conftest.py in_process)."""
    return [sys.executable, "-m", "pipeline", *SMALL, f"hydra.run.dir={run_dir}", f"store.root={store}",
            *in_process(overrides)]


def run(run_dir: Path, store: Path | str, *overrides: str) -> subprocess.CompletedProcess:
    return subprocess.run(command(run_dir, store, *overrides), cwd=ROOT, capture_output=True, text=True,
                          timeout=TIMEOUT)


def ok(proc: subprocess.CompletedProcess) -> subprocess.CompletedProcess:
    assert proc.returncode == 0, f"pipeline failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}"
    return proc


def manifest(run_dir: Path) -> dict:
    return json.loads((run_dir / "manifest.json").read_text())


def n_artifacts(store: Path) -> int:
    return sum(1 for p in store.glob("*/*/zarr.json") if not p.parent.name.startswith("."))


def snapshot(store: Path) -> dict[str, bytes]:
    """Every file of every artifact, by relative path; dot-named files and folders are not artifacts."""
    out = {}
    for folder, dirs, files in os.walk(store):
        dirs[:] = [d for d in dirs if not d.startswith(".")]
        for name in files:
            if not name.startswith("."):
                path = Path(folder) / name
                out[str(path.relative_to(store))] = path.read_bytes()
    return out


def assert_same_store(store: Path, reference: dict[str, bytes]) -> None:
    got = snapshot(store)
    assert sorted(got) == sorted(reference), "the store holds other files than the uninterrupted run's"
    differ = [name for name in reference if got[name] != reference[name]]
    assert not differ, f"files differ from the uninterrupted run's: {differ[:5]}"


def wait_for(proc: subprocess.Popen, store: Path, at_least: int, limit: float = 90.0) -> int:
    """Poll until the store holds `at_least` artifacts (the run is mid-way); returns the count."""
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline:
        count = n_artifacts(store) if store.exists() else 0
        if count >= at_least:
            return count
        if proc.poll() is not None:
            raise AssertionError(f"the run ended ({proc.returncode}) before {at_least} artifacts appeared")
        time.sleep(0.05)
    proc.kill()
    raise AssertionError(f"fewer than {at_least} artifacts after {limit} s")


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """One uninterrupted run: its store's bytes and its manifest."""
    base = tmp_path_factory.mktemp("reference")
    ok(run(base / "run", base / "store"))
    return base / "store", snapshot(base / "store"), manifest(base / "run")


def test_killed_pipeline_resumes_to_identical_bytes(tmp_path, reference):
    _, expected, first = reference
    total = len(first["tasks"])
    store = tmp_path / "store"
    # the default executor: the pipeline process dies with its worker processes mid-task
    proc = subprocess.Popen(command(tmp_path / "killed", store, "executor=processes"), cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        seen = wait_for(proc, store, at_least=8)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGKILL
    done = n_artifacts(store)
    assert seen <= done < total, "the kill did not land mid-run"
    assert not (tmp_path / "killed" / "manifest.json").exists()
    ok(run(tmp_path / "resumed", store))
    resumed = manifest(tmp_path / "resumed")
    statuses = [t["status"] for t in resumed["tasks"]]
    assert statuses.count("cached") >= done and "computed" in statuses
    assert resumed["metrics"] == first["metrics"]
    assert_same_store(store, expected)


def _worker_processes(pid: int) -> list[psutil.Process]:
    """The LocalCluster's worker processes: spawned children of the pipeline process."""
    out = []
    for child in psutil.Process(pid).children(recursive=True):
        try:
            cmdline = " ".join(child.cmdline())
        except psutil.Error:
            continue
        if "spawn_main" in cmdline and "resource_tracker" not in cmdline:
            out.append(child)
    return out


def test_killed_worker_is_replaced_and_results_are_identical(tmp_path, reference):
    _, expected, first = reference
    store = tmp_path / "store"
    proc = subprocess.Popen(command(tmp_path / "run", store, "executor=distributed", "executor.n_workers=2"),
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        wait_for(proc, store, at_least=6)
        workers = _worker_processes(proc.pid)
        assert len(workers) == 2, f"expected 2 worker processes, found {workers}"
        victim = workers[0]
        victim.send_signal(signal.SIGKILL)
        victim.wait(timeout=30)
        killed_at = n_artifacts(store)
        out, _ = proc.communicate(timeout=TIMEOUT)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, out
    assert killed_at < len(first["tasks"]), "the worker died after the run had finished its work"
    assert victim.pid not in {p.pid for p in psutil.Process().children(recursive=True)}
    assert manifest(tmp_path / "run")["metrics"] == first["metrics"]
    assert_same_store(store, expected)


def test_two_runs_on_one_store_at_once(tmp_path, reference):
    _, expected, first = reference
    store = tmp_path / "store"
    procs = [subprocess.Popen(command(tmp_path / f"run{i}", store, "executor=processes", "executor.n_workers=1"), cwd=ROOT,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True) for i in range(2)]
    try:
        outs = [p.communicate(timeout=TIMEOUT)[0] for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    for p, out in zip(procs, outs):
        assert p.returncode == 0, out
    checker = Store(store)
    for i in range(2):
        m = manifest(tmp_path / f"run{i}")
        assert m["metrics"] == first["metrics"]
        for task in m["tasks"]:
            assert checker.verify(task["stage"], task["key"]) == []
            assert checker.problems(task["stage"], task["key"], full=True) == []
    leftovers = [p for p in store.glob("*/.*")]
    assert not leftovers, f"temp folders left behind: {leftovers}"
    assert_same_store(store, expected)


def _corrupt(store: Path, first: dict, which=("encode", "render", "grasps")) -> dict[str, str]:
    """Alter one chunk (encode), truncate another (render), truncate one artifact's metadata (grasps);
    returns stage -> the key hit."""
    by_stage = {}
    for task in first["tasks"]:
        by_stage.setdefault(task["stage"], task["key"])
    if "encode" not in which:
        return {}
    encode = store / "encode" / by_stage["encode"]
    chunk = next(p for p in sorted((encode / "x").rglob("*")) if p.is_file() and p.name != "zarr.json")
    data = bytearray(chunk.read_bytes())
    data[len(data) // 2] ^= 0xFF
    chunk.write_bytes(bytes(data))
    if which == ("encode",):
        return {"encode": by_stage["encode"]}
    render = store / "render" / by_stage["render"]
    chunk = next(p for p in sorted((render / "depth").rglob("*")) if p.is_file() and p.name != "zarr.json")
    chunk.write_bytes(chunk.read_bytes()[: chunk.stat().st_size // 2])
    meta = store / "grasps" / by_stage["grasps"] / "zarr.json"
    meta.write_bytes(meta.read_bytes()[: meta.stat().st_size // 2])
    return {s: by_stage[s] for s in ("encode", "render", "grasps")}


def test_corrupt_artifacts_are_detected_and_recomputed(tmp_path, reference):
    """A cached artifact nothing reads gets the cheap check alone: broken metadata (grasps) is caught and
    recomputed, altered chunks (encode, render) are not read, so not seen. Once train must recompute, it
    reads encode: re-hashed, found corrupt, recomputed; that reads render: re-hashed too, recomputed."""
    ref_store, expected, first = reference
    store = tmp_path / "store"
    shutil.copytree(ref_store, store)
    hit = _corrupt(store, first)
    checker = Store(store)
    assert checker.problems("encode", hit["encode"], full=True)
    assert checker.problems("render", hit["render"], full=True)
    assert checker.problems("grasps", hit["grasps"], full=True)
    proc = ok(run(tmp_path / "run", store))  # store.verify=true is the default
    again = manifest(tmp_path / "run")
    repaired = {(t["stage"], t["key"]) for t in again["tasks"] if t["status"] == "computed"}
    assert repaired == {("grasps", hit["grasps"])}, repaired
    assert f"grasps/{hit['grasps']} is corrupt" in proc.stderr and "encode/" not in proc.stderr
    for task in first["tasks"]:
        if task["stage"] in ("train", "evaluate"):
            shutil.rmtree(store / task["stage"] / task["key"])
    proc = ok(run(tmp_path / "run2", store))
    again = manifest(tmp_path / "run2")
    computed = {(t["stage"], t["key"]) for t in again["tasks"] if t["status"] == "computed"}
    assert computed == {("encode", hit["encode"]), ("render", hit["render"])} | {
        (t["stage"], t["key"]) for t in first["tasks"] if t["stage"] in ("train", "evaluate")}, computed
    assert all("repaired" in t for t in again["tasks"] if t["stage"] in ("encode", "render") and
               t["status"] == "computed")
    for stage in hit:
        if stage != "grasps":
            assert f"{stage}/{hit[stage]} is corrupt" in proc.stderr
        assert list((store / stage).glob(f".corrupt-{hit[stage]}-*")), "the corrupt copy was not kept aside"
    assert again["metrics"] == first["metrics"]
    assert_same_store(store, expected)


def test_audit_rehashes_every_cached_artifact(tmp_path, reference):
    ref_store, expected, first = reference
    store = tmp_path / "store"
    shutil.copytree(ref_store, store)
    hit = _corrupt(store, first)
    proc = ok(run(tmp_path / "run", store, "store.audit=true"))
    again = manifest(tmp_path / "run")
    repaired = {(t["stage"], t["key"]) for t in again["tasks"] if t["status"] == "computed"}
    assert repaired == set(hit.items()), repaired
    assert all("repaired" in t for t in again["tasks"] if t["status"] == "computed")
    for stage in hit:
        assert f"{stage}/{hit[stage]} is corrupt" in proc.stderr
    assert again["metrics"] == first["metrics"]
    assert_same_store(store, expected)


def test_corrupt_input_is_refused_without_verify(tmp_path, reference):
    """With store.verify=false a cached artifact is trusted, but a task never computes from altered bytes:
    every array it loads is checked against its checksum."""
    ref_store, _, first = reference
    store = tmp_path / "store"
    shutil.copytree(ref_store, store)
    hit = _corrupt(store, first, which=("encode",))
    for task in first["tasks"]:
        if task["stage"] in ("train", "evaluate"):
            shutil.rmtree(store / task["stage"] / task["key"])
    before = snapshot(store)
    proc = run(tmp_path / "run", store, "store.verify=false")
    assert proc.returncode != 0
    assert "refused a corrupt input" in proc.stderr
    assert f"encode/{hit['encode']}: array 'x'" in proc.stderr  # "does not match its checksum" or "unreadable"
    assert snapshot(store) == before, "the store changed"
    assert not (tmp_path / "run" / "manifest.json").exists()


def test_training_killed_mid_fit_resumes_from_its_checkpoint(tmp_path):
    """Killed after an epoch's checkpoint, the next run trains only the epochs left, to the same bytes."""
    epochs = ["train.max_epochs=6"]
    ok(run(tmp_path / "straight", tmp_path / "reference", *epochs))
    expected = snapshot(tmp_path / "reference")
    store = tmp_path / "store"
    proc = subprocess.Popen(command(tmp_path / "killed", store, *epochs), cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + TIMEOUT
        while not list(store.glob(".work/train/*/last.ckpt")):
            assert proc.poll() is None, "the run ended before training wrote a checkpoint"
            assert time.monotonic() < deadline, "no training checkpoint appeared"
            time.sleep(0.02)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert not list(store.glob("train/*/zarr.json")), "the kill landed after training had finished"
    resumed = ok(run(tmp_path / "resumed", store, *epochs))
    assert "resuming training from" in resumed.stdout
    log = (tmp_path / "resumed" / "__main__.log").read_text()
    assert "train epoch 1/6" not in log and "train epoch 6/6" in log  # the first epoch was not trained again
    assert_same_store(store, expected)
    assert not list(store.glob(".work/train/*")), "the work folder outlived its artifact"
