"""Run the task list as a Dask graph on a local scheduler and collect one record per task."""
from __future__ import annotations

import os
import sys
import time
import traceback
from collections import OrderedDict
from dataclasses import dataclass

import dask
import dask.multiprocessing
import dask.threaded
from dask.diagnostics import ProgressBar

from pipeline.graph import Task
from pipeline.stage import STAGES, RunContext
from pipeline.store import Store


class TaskFailed(RuntimeError):
    pass


@dataclass(frozen=True)
class Runtime:
    store_root: str
    device: str
    threads_per_task: int
    threads_aggregate: int
    log_dir: str | None


def _set_threads(n: int) -> None:
    import torch

    if torch.get_num_threads() != n:
        torch.set_num_threads(n)


def run_task(task: Task, runtime: Runtime, *upstream: dict) -> dict:
    """Compute one artifact unless the store already holds it. Runs in a worker; plain data in and out."""
    import pipeline.stages  # noqa: F401  (registers the stages in worker processes)

    store = Store(runtime.store_root)
    start = time.perf_counter()
    record = {"stage": task.stage, "key": task.key, "path": str(store.path(task.stage, task.key)),
              "split": task.split, "scene": task.scene, "environment": task.environment}
    if store.exists(task.stage, task.key):
        return {**record, "status": "cached", "seconds": time.perf_counter() - start}
    stage = STAGES[task.stage]
    threads = runtime.threads_per_task if stage.per_scene else runtime.threads_aggregate
    _set_threads(threads)
    log_dir = os.path.join(runtime.log_dir, task.stage, task.key[:16]) if runtime.log_dir else None
    context = RunContext(device=runtime.device, num_threads=threads, log_dir=log_dir)
    where = f"stage {task.stage!r}" + (f" ({task.split} scene {task.scene})" if task.split else "")
    try:
        inputs = {name: store.open(stage_name, key) for name, (stage_name, key) in task.inputs.items()}
        output = stage.fn(task.params, inputs, context)
        attrs = {"stage": task.stage, "key": task.key, "version": stage.version, "params": task.params,
                 "inputs": {name: key for name, (_, key) in task.inputs.items()}}
        if task.split is not None:
            attrs.update(split=task.split, scene_index=task.scene)
        store.write(task.stage, task.key, output, attrs)
    except TaskFailed:
        raise
    except Exception as err:
        detail = "".join(traceback.format_exception_only(type(err), err)).strip()
        raise TaskFailed(f"{where} failed: {detail}") from err
    return {**record, "status": "computed", "seconds": time.perf_counter() - start}


def _collect(*records: dict) -> list[dict]:
    return list(records)


def run_tasks(tasks: list[Task], runtime: Runtime, executor: dict, progress: bool = True) -> list[dict]:
    """One Dask task per Task; dependencies follow the artifact inputs."""
    graph: dict = {}
    for task in tasks:
        deps = [f"{stage}-{key}" for stage, key in task.inputs.values()]
        graph[task.id] = (run_task, task, runtime, *deps)
    graph["collect"] = (_collect, *[t.id for t in tasks])
    kind = executor.get("name", "threads")
    workers = int(executor.get("n_workers") or 1)
    if kind == "threads":
        get = dask.threaded.get
        kwargs = {"num_workers": workers}
    elif kind == "processes":
        get = dask.multiprocessing.get
        kwargs = {"num_workers": workers}
        dask.config.set({"multiprocessing.context": "spawn"})
    elif kind == "sync":
        get = dask.get
        kwargs = {}
    else:
        raise ValueError(f"executor={kind!r} is not one of threads, processes, sync")
    if progress:
        with ProgressBar(out=sys.stderr, dt=0.5):
            return get(graph, "collect", **kwargs)
    return get(graph, "collect", **kwargs)


def stage_summary(records: list[dict]) -> list[str]:
    """One line per stage: how much was computed and how much came from the cache."""
    rows: OrderedDict[str, dict] = OrderedDict()
    for r in records:
        row = rows.setdefault(r["stage"], {"computed": 0, "cached": 0, "seconds": 0.0})
        row[r["status"]] += 1
        row["seconds"] += r["seconds"]
    return [f"{stage:<11} {row['computed']:4d} computed, {row['cached']:4d} cached, {row['seconds']:8.2f} s"
            for stage, row in rows.items()]
