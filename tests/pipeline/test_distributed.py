"""executor=distributed on loopback: a LocalCluster started by the pipeline (with an fsspec file:// store),
and a scheduler + workers started separately (`dask scheduler`, `dask worker`) joined via executor.address,
with train / evaluate routed to the worker that offers a GPU resource. Both give the same bytes."""
from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pipeline.engine.task import usable_cores
from tests.pipeline.test_faults import ROOT, SMALL, TIMEOUT, manifest, n_artifacts, snapshot

DASK = str(Path(sys.executable).with_name("dask"))
CORES = usable_cores()  # what thread_counts sizes the LocalCluster by
# The LocalCluster's automatic torch threads (2 workers x 1 thread), stated explicitly for the joined cluster.
THREADS = [f"executor.task_threads={max(1, CORES // 2)}", f"executor.train_threads={CORES}"]


def pipeline(run_dir: Path, store: str, *overrides: str) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "pipeline", *SMALL, f"hydra.run.dir={run_dir}", f"store.root={store}",
           "executor=distributed", *overrides]
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=TIMEOUT)


@pytest.fixture(scope="module")
def local_cluster(tmp_path_factory):
    base = tmp_path_factory.mktemp("localcluster")
    url = f"file://{base / 'store'}"
    proc = pipeline(base / "run", url, "executor.n_workers=2")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return base, url, proc


def test_local_cluster_runs_the_smoke_dag_into_a_url_store(local_cluster):
    base, url, proc = local_cluster
    assert "dask: LocalCluster at tcp://127.0.0.1:" in proc.stdout and "dashboard http://" in proc.stdout
    m = manifest(base / "run")
    assert m["store"] == url
    assert all(t["status"] == "computed" for t in m["tasks"])
    assert all(t["path"] == f"{url}/{t['stage']}/{t['key']}" for t in m["tasks"])
    assert len({t["worker"] for t in m["tasks"]}) == 2, "both workers should have run tasks"
    assert n_artifacts(base / "store") == len(m["tasks"])
    assert not list((base / "store").glob("*/.tmp-*"))
    assert m["metrics"]["n_proposals"] > 0


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """`dask scheduler` and two `dask worker`s on loopback, one of them offering GPU=1."""
    from distributed import Client

    base = tmp_path_factory.mktemp("cluster")
    sched_file = base / "scheduler.json"
    logs = open(base / "cluster.log", "w")
    procs = [subprocess.Popen([DASK, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                               "--scheduler-file", str(sched_file)], stdout=logs, stderr=logs)]
    try:
        deadline = time.monotonic() + 60
        while not sched_file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert sched_file.exists(), "the scheduler did not start"
        common = ["--scheduler-file", str(sched_file), "--nthreads", "1", "--host", "127.0.0.1", "--no-dashboard"]
        procs.append(subprocess.Popen([DASK, "worker", *common, "--name", "cpu"], stdout=logs, stderr=logs, cwd=ROOT))
        procs.append(subprocess.Popen([DASK, "worker", *common, "--name", "gpu", "--resources", "GPU=1"],
                                      stdout=logs, stderr=logs, cwd=ROOT))
        address = json.loads(sched_file.read_text())["address"]
        with Client(address, timeout=30) as client:
            client.wait_for_workers(2, timeout=60)
            names = {info["name"]: addr for addr, info in client.scheduler_info(n_workers=-1)["workers"].items()}
        yield address, names
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=10)
        logs.close()


def test_joined_scheduler_routes_training_to_the_gpu_worker_with_identical_bytes(tmp_path, cluster, local_cluster):
    address, names = cluster
    store = tmp_path / "store"
    proc = pipeline(tmp_path / "run", str(store), f"executor.address={address}", "executor.train_resources={GPU:1}",
                    *THREADS)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert f"dask: scheduler {address}" in proc.stdout
    m = manifest(tmp_path / "run")
    for task in m["tasks"]:
        if task["stage"] in ("train", "evaluate"):
            assert task["worker"] == names["gpu"], task
    assert {t["worker"] for t in m["tasks"]} <= set(names.values())
    base, _, _ = local_cluster
    assert m["metrics"] == manifest(base / "run")["metrics"]
    # A plain folder and a file:// URL, a LocalCluster and a joined one: the same bytes.
    assert snapshot(store) == snapshot(base / "store")
    # Run again against the same cluster: everything is cached.
    again = pipeline(tmp_path / "again", str(store), f"executor.address={address}", *THREADS)
    assert again.returncode == 0, again.stderr
    assert {t["status"] for t in manifest(tmp_path / "again")["tasks"]} == {"cached"}


def test_resources_no_worker_offers_are_refused(tmp_path, cluster):
    address, _ = cluster
    proc = pipeline(tmp_path / "run", str(tmp_path / "store"), f"executor.address={address}",
                    "executor.train_resources={TPU:1}")
    assert proc.returncode != 0
    assert "executor.train_resources={'TPU': 1}: no worker offers them" in proc.stderr
    assert n_artifacts(tmp_path / "store") == 0


def test_unreachable_scheduler_is_named(tmp_path):
    proc = pipeline(tmp_path / "run", str(tmp_path / "store"), "executor.address=tcp://127.0.0.1:9",
                    "executor.connect_timeout_s=3")
    assert proc.returncode != 0
    assert "executor.address='tcp://127.0.0.1:9': cannot reach the scheduler" in proc.stderr
    assert not (tmp_path / "run" / "manifest.json").exists()
    assert n_artifacts(tmp_path / "store") == 0


def test_a_restarted_worker_gets_the_preload_plugin():
    """The stages' imports run on every worker through a plugin: also on one restarted after the start."""
    from distributed import Client, LocalCluster

    from pipeline.engine.execute import preload_workers
    from pipeline.engine.worker_plugin import preload_seconds

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster, \
            Client(cluster) as client:
        assert set(client.run(preload_seconds).values()) == {0.0}
        assert preload_workers(client, "pipeline.stages:REGISTRY", ("encode",)) > 0.0
        [before] = client.scheduler_info()["workers"]
        client.restart_workers([before])
        client.wait_for_workers(1)
        [after] = client.scheduler_info()["workers"]
        assert after != before  # a new worker process
        assert all(s > 0.0 for s in client.run(preload_seconds).values())  # it imported on joining
