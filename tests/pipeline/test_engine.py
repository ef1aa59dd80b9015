"""The engine on its own: a two-stage toy graph built and run with no robot code imported, in the driver or
in its workers."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

SCRIPT = r'''
import json, os, sys
os.environ.pop("OPENBLAS_NUM_THREADS", None)  # the engine sets it for its worker processes
from pipeline.engine.execute import Runtime, run_tasks
from pipeline.engine.graph import Item, build_tasks
from pipeline.engine.store import Store
from tests.pipeline.toy_engine_stages import TOY, domain_modules

store_root, executor = sys.argv[1], sys.argv[2]
items = [Item(address=(i,), group="odd" if i % 2 else "even", position=i, identity={"offset": float(i)},
              labels={"item": i}, name=f"item {i}") for i in range(4)]
tasks = build_tasks(TOY, {"scale": 2.0}, items, aggregate_labels={"item": None})
Store(store_root).prepare()
runtime = Runtime(store_root=store_root, device="cpu", threads_per_task=1, threads_aggregate=1, log_dir=None,
                  registry="tests.pipeline.toy_engine_stages:TOY")
records = run_tasks(tasks, runtime, {"name": executor, "n_workers": 2}, progress=False)
total = Store(store_root).open("total", tasks[-1].key)
print(json.dumps({"records": records, "sum": float(total["sum"][0]), "inputs": total.attrs["inputs_seen"],
                  "total_worker_modules": total.attrs["worker_modules"],
                  "item_worker_modules": sorted({m for t in tasks[:-1] for m in Store(store_root).open(t.stage, t.key).attrs["worker_modules"]}),
                  "driver_modules": domain_modules(),
                  "item_native_threads": sorted({str(Store(store_root).open(t.stage, t.key).attrs["native_threads"]) for t in tasks[:-1]}),
                  "driver_native_threads": os.environ.get("OPENBLAS_NUM_THREADS")}))
'''


@pytest.mark.parametrize("executor", ["sync", "processes"])
def test_a_toy_graph_runs_on_the_engine_without_the_application(tmp_path, executor):
    proc = subprocess.run([sys.executable, "-c", SCRIPT, str(tmp_path / "store"), executor], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["driver_modules"] == [] and out["item_worker_modules"] == [] and out["total_worker_modules"] == []
    assert out["sum"] == sum(2.0 * k + i for i in range(4) for k in range(4))  # 4 items x (0, 2, 4, 6) + offsets
    assert out["inputs"] == ["numbers@even/00000", "numbers@even/00002", "numbers@odd/00001", "numbers@odd/00003"]
    records = out["records"]
    assert [r["stage"] for r in records] == ["numbers"] * 4 + ["total"]
    assert [r["item"] for r in records] == [0, 1, 2, 3, None] and {r["status"] for r in records} == {"computed"}
    # worker processes start with numpy's BLAS pool at the task's thread count (1 here); the driver's environment is
    # as it was (sync runs in the driver, whose pools were sized when it loaded them)
    assert out["item_native_threads"] == (["1"] if executor == "processes" else ["None"])
    assert out["driver_native_threads"] is None


def test_worker_processes_native_thread_counts_leave_the_users_setting(monkeypatch):
    import os

    from pipeline.engine import task

    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    assert task.native_thread_env(2) == {"OPENBLAS_NUM_THREADS": "2"}
    assert task.native_thread_env(0) == {"OPENBLAS_NUM_THREADS": "1"}
    with task.worker_environment(task.native_thread_env(3)):
        assert os.environ["OPENBLAS_NUM_THREADS"] == "3"
    assert "OPENBLAS_NUM_THREADS" not in os.environ
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "4")  # the user's choice stands
    assert task.native_thread_env(1) == {}


def test_the_engine_package_imports_nothing_of_the_application():
    """Source check: no module of pipeline/engine names the application's packages or its domain."""
    engine = ROOT / "pipeline" / "engine"
    for path in sorted(engine.glob("*.py")):
        text = path.read_text()
        for needle in ("import components", "from components", "pipeline.stages", "pipeline.layout", "import torch",
                       "per_scene", "scene_index", "robot"):
            assert needle not in text, f"{path.name} mentions {needle!r}"


@pytest.mark.parametrize("driver_alive", [True, False])
def test_a_worker_started_after_its_driver_died_exits(driver_alive):
    """A process worker watches the driver's pid it was given, not its own first parent: one that the pool was
    still starting when the driver was killed starts orphaned (its parent already init) and must exit, not
    wait on its call queue forever."""
    script = ("import os, sys, time\n"
              "from pipeline.engine.execute import _exit_with_parent\n"
              f"_exit_with_parent(os.getppid() if {driver_alive} else -1, interval_s=0.05)\n"
              "time.sleep(0.3)\n"
              "print('alive')\n")
    proc = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert (proc.returncode, proc.stdout.strip()) == ((0, "alive") if driver_alive else (1, ""))


def test_local_executors_size_themselves_to_the_cores_this_process_may_use(monkeypatch):
    """Under taskset or a container's cpuset, one worker and one thread per usable core, not per machine core."""
    import os

    from pipeline.engine import task

    if not hasattr(os, "sched_getaffinity"):
        pytest.skip("no CPU affinity on this platform")
    monkeypatch.setattr(os, "cpu_count", lambda: 16)
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {3})
    assert task.usable_cores() == 1
    assert task.local_workers({"name": "processes", "n_workers": None}) == 1
    assert task.thread_counts({"name": "processes", "n_workers": None}) == {"threads_per_task": 1, "threads_aggregate": 1}
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1, 2, 3})
    assert task.local_workers({"name": "processes", "n_workers": None}) == 4
    assert task.thread_counts({"name": "threads", "n_workers": 2}) == {"threads_per_task": 2, "threads_aggregate": 4}


def test_a_stage_with_runs_when_has_tasks_only_where_its_predicate_holds():
    from pipeline.engine.graph import Item, build_tasks
    from pipeline.engine.stage import Registry, StageOutput

    registry = Registry()
    wanted = lambda p: bool(p["extra"]["on"])  # noqa: E731

    @registry.register("base", "1", reads=())
    def base(params, inputs, context):
        return StageOutput({})

    @registry.register("extra", "1", reads=("extra",), inputs=("base",), runs_when=wanted)
    def extra(params, inputs, context):
        return StageOutput({})

    @registry.register("total", "1", reads=("extra",), inputs=("base@all",), optional_inputs={"extra@all": wanted},
                       per_item=False)
    def total(params, inputs, context):
        return StageOutput({})

    items = [Item(address=(i,), group="all", position=i, identity={"i": i}) for i in range(3)]
    for on in (True, False):
        tasks = build_tasks(registry, {"extra": {"on": on}}, items)
        assert [t.stage for t in tasks] == ["base", "extra"] * 3 * on + ["base"] * 3 * (not on) + ["total"]
        assert sum(name.startswith("extra@") for name in tasks[-1].inputs) == 3 * on
    # an aggregate that reads it whatever the config says: named where it does not run
    registry.register("strict", "1", reads=(), inputs=("extra@all",), per_item=False)(total)
    with pytest.raises(ValueError, match="'extra' does not run for the all items"):
        build_tasks(registry, {"extra": {"on": False}}, items)
    with pytest.raises(ValueError, match="runs_when"):
        registry.register("bad", "1", reads=(), per_item=False, runs_when=wanted)(lambda *a: None)


def test_an_artifact_view_reloads_what_it_released():
    import numpy as np

    from pipeline.engine.stage import ArtifactView

    loads = []

    def loader(name):
        loads.append(name)
        return np.arange(3) + len(loads)

    view = ArtifactView("s", "k", {}, loader, ["a", "b"])
    first = view["a"]
    assert view["a"] is first and loads == ["a"]  # kept while held
    view.release("a")
    assert view["a"] is not first and loads == ["a", "a"]
    view["b"]
    view.release()  # all
    view["b"]
    assert loads == ["a", "a", "b", "b"]
