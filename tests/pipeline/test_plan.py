"""The plan of a run (pipeline/engine/plan.py) on a toy chain a -> b -> c, in-process: a fully cached re-run reads
no array, and a corrupt cached artifact is caught exactly when a computing task reads it."""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

import pipeline.engine.store as store_module
from pipeline.engine.execute import Runtime, TaskFailed, run_tasks
from pipeline.engine.graph import Task
from pipeline.engine.keys import content_key
from pipeline.engine.stage import Registry, StageOutput
from pipeline.engine.store import Store

SYNC = {"name": "sync", "n_workers": 1}


def _a(params, inputs, context):
    return StageOutput({"v": np.arange(1000, dtype=np.float64) * params["scale"]})


def _b(params, inputs, context):
    return StageOutput({"v": inputs["toy_a"]["v"] + 1.0})


def _c(params, inputs, context):
    return StageOutput({"v": inputs["toy_b"]["v"] * 2.0})


# Three toy stages in a registry of their own (the runtime names it for the workers)
TOY = Registry()
for _name, _fn, _inputs in (("toy_a", _a, ()), ("toy_b", _b, ("toy_a",)), ("toy_c", _c, ("toy_b",))):
    TOY.register(_name, "1", reads=(), inputs=_inputs)(_fn)


@pytest.fixture
def chain(tmp_path):
    """The toy stages' tasks for one item, in run order."""
    tasks, keys = [], {}
    for name, inputs in (("toy_a", ()), ("toy_b", ("toy_a",)), ("toy_c", ("toy_b",))):
        params = {"scale": 3.0} if name == "toy_a" else {}
        keys[name] = content_key(name, "1", params, {i: keys[i] for i in inputs})
        tasks.append(Task(name, keys[name], params, {i: (i, keys[i]) for i in inputs},
                          {"split": "train", "scene": 0, "environment": None, "role": "train"}))
    store = Store(tmp_path / "store")
    store.prepare()
    return tasks, store


def runtime(store: Store, verify: bool = True, audit: bool = False) -> Runtime:
    return Runtime(store_root=str(store.root), device="cpu", threads_per_task=1, threads_aggregate=1, log_dir=None,
                   verify=verify, audit=audit, registry="tests.pipeline.test_plan:TOY")


@pytest.fixture
def reads(monkeypatch):
    """Counts, per stage, the arrays hashed (every checked read and every verification hashes) and the
    artifacts opened through the store (opening reads the group through zarr)."""
    counts = {"hashed": 0, "opened": []}
    real_checksum, real_open = store_module.array_checksum, Store.open

    def checksum(array):
        counts["hashed"] += 1
        return real_checksum(array)

    def open_(self, stage, key, check=True):
        counts["opened"].append(stage)
        return real_open(self, stage, key, check)

    monkeypatch.setattr(store_module, "array_checksum", checksum)
    monkeypatch.setattr(Store, "open", open_)
    return counts


def status(records: list[dict]) -> dict[str, str]:
    return {r["stage"]: r["status"] for r in records}


def corrupt_chunk(store: Store, task: Task) -> None:
    chunk = next(p for p in sorted(Path(store.path(task.stage, task.key), "v").rglob("*"))
                 if p.is_file() and p.name != "zarr.json")
    data = bytearray(chunk.read_bytes())
    data[len(data) // 2] ^= 0xFF
    chunk.write_bytes(bytes(data))


def result(store: Store, task: Task) -> np.ndarray:
    return store.open(task.stage, task.key)["v"]


def test_fully_cached_rerun_reads_no_array(chain, reads):
    tasks, store = chain
    first = run_tasks(tasks, runtime(store), SYNC, progress=False)
    assert status(first) == {"toy_a": "computed", "toy_b": "computed", "toy_c": "computed"}
    reads["hashed"], reads["opened"] = 0, []
    timings = {}
    again = run_tasks(tasks, runtime(store), SYNC, progress=False, timings=timings)
    assert status(again) == {"toy_a": "cached", "toy_b": "cached", "toy_c": "cached"}
    assert [r["key"] for r in again] == [t.key for t in tasks]  # the manifest's rows, in the run's order
    assert all(r["seconds"] >= 0 and r["path"] == str(store.path(r["stage"], r["key"])) for r in again)
    assert reads == {"hashed": 0, "opened": []}, "a cached task's artifact (or one upstream of it) was read"
    assert timings["preload_seconds"] == 0.0 and timings["plan_seconds"] >= 0


def test_only_the_inputs_of_a_computing_task_are_verified(chain, reads):
    tasks, store = chain
    run_tasks(tasks, runtime(store), SYNC, progress=False)
    a, b, c = tasks
    shutil.rmtree(store.path(c.stage, c.key))
    reads["hashed"], reads["opened"] = 0, []
    again = run_tasks(tasks, runtime(store), SYNC, progress=False)
    assert status(again) == {"toy_a": "cached", "toy_b": "cached", "toy_c": "computed"}
    # b re-hashed by the plan, then checked as c loads it; a (read by no computing task) never opened
    assert "toy_a" not in reads["opened"] and "toy_b" in reads["opened"]


def test_corrupt_upstream_is_caught_when_a_downstream_task_recomputes(chain, capfd):
    tasks, store = chain
    run_tasks(tasks, runtime(store), SYNC, progress=False)
    a, b, c = tasks
    expected = result(store, c)
    corrupt_chunk(store, a)
    corrupt_chunk(store, b)
    # All cached: nothing reads a or b, so their chunks are not looked at (the cheap check passes).
    assert status(run_tasks(tasks, runtime(store), SYNC, progress=False)) == {
        "toy_a": "cached", "toy_b": "cached", "toy_c": "cached"}
    assert store.problems(b.stage, b.key, full=True)
    # c must recompute: it reads b, so b is re-hashed, found corrupt, recomputed; that reads a, which is
    # re-hashed in the plan's next wave, found corrupt and recomputed too.
    shutil.rmtree(store.path(c.stage, c.key))
    again = run_tasks(tasks, runtime(store), SYNC, progress=False)
    assert status(again) == {"toy_a": "computed", "toy_b": "computed", "toy_c": "computed"}
    assert [bool(r.get("repaired")) for r in again] == [True, True, False]
    err = capfd.readouterr().err
    assert f"toy_a/{a.key} is corrupt" in err and f"toy_b/{b.key} is corrupt" in err
    np.testing.assert_array_equal(result(store, c), expected)
    assert all(store.problems(t.stage, t.key, full=True) == [] for t in tasks)


def test_audit_rehashes_what_nothing_reads(chain):
    tasks, store = chain
    run_tasks(tasks, runtime(store), SYNC, progress=False)
    corrupt_chunk(store, tasks[0])
    again = run_tasks(tasks, runtime(store, audit=True), SYNC, progress=False)
    assert status(again) == {"toy_a": "computed", "toy_b": "cached", "toy_c": "cached"}
    assert store.problems("toy_a", tasks[0].key, full=True) == []


def test_broken_metadata_is_caught_by_the_cheap_check(chain):
    tasks, store = chain
    run_tasks(tasks, runtime(store), SYNC, progress=False)
    meta = Path(store.path(tasks[1].stage, tasks[1].key), "zarr.json")
    meta.write_bytes(meta.read_bytes()[:40])
    [problem] = store.check(tasks[1].stage, tasks[1].key)
    assert "is unreadable" in problem
    again = run_tasks(tasks, runtime(store), SYNC, progress=False)
    assert status(again) == {"toy_a": "cached", "toy_b": "computed", "toy_c": "cached"}
    shutil.rmtree(Path(store.path(tasks[2].stage, tasks[2].key), "v"))  # an array gone: incomplete
    assert store.check(tasks[2].stage, tasks[2].key) == ["array 'v' is missing"]


def test_without_verify_a_corrupt_input_is_refused(chain):
    tasks, store = chain
    run_tasks(tasks, runtime(store), SYNC, progress=False)
    corrupt_chunk(store, tasks[1])
    shutil.rmtree(store.path(tasks[2].stage, tasks[2].key))
    with pytest.raises(TaskFailed, match="refused a corrupt input"):
        run_tasks(tasks, runtime(store, verify=False), SYNC, progress=False)
