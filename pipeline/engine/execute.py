"""Run the task list as one Dask graph: on a local scheduler (threads, processes, sync) or on a
dask.distributed cluster (pipeline/engine/cluster.py), one record per task. The task protocol itself (what
one task does in its worker) is pipeline/engine/task.py."""
from __future__ import annotations

import concurrent.futures
import contextlib
import dataclasses
import logging
import logging.handlers
import multiprocessing
import os
import sys
import threading
import time
import uuid
from collections import OrderedDict

import dask
import dask.multiprocessing
import dask.threaded

from pipeline.engine.cluster import ExecutorError, open_cluster, preload_workers, run_on_client
from pipeline.engine.graph import Task
from pipeline.engine.plan import plan_tasks
from pipeline.engine.progress import DaskProgress, StageProgress
from pipeline.engine.stage import load_registry
from pipeline.engine.store import Store
from pipeline.engine.task import (RUN_SPECIFIC_SUFFIX, Runtime, TaskFailed, local_workers, native_thread_env, run_task,
                                   thread_counts, usable_cores, worker_environment)

# the names callers import from here (the CLI, the sweep, benchmarks, tests)
__all__ = ["ExecutorError", "RUN_SPECIFIC_SUFFIX", "Runtime", "TaskFailed", "build_graph", "open_cluster",
           "preload_workers", "run_on_client", "run_task", "run_tasks", "stage_summary", "thread_counts"]

log = logging.getLogger("pipeline.run")


@contextlib.contextmanager
def _keep_streams():
    """Undo any sys.stdout / sys.stderr swap that tasks run in this process leaked (see pipeline.engine.task._real_stderr)."""
    streams = sys.stdout, sys.stderr
    try:
        yield
    finally:
        sys.stdout, sys.stderr = streams


def _collect(*records: dict) -> list[dict]:
    return list(records)


def build_graph(tasks: list[Task], runtime: Runtime, executor: dict):
    """The one Dask graph every executor runs: a node per Task (dependencies follow the artifact inputs)
    plus "collect". Inputs outside `tasks` are taken as done (the plan found them cached). Aggregate
    tasks sit in their own layer, annotated with `executor.train_resources` (dask.distributed routes them
    to a worker that offers those resources).

    On one machine (every executor but a joined cluster, `executor.address`) the aggregates also wait for
    every per-item task ("items-done"): an aggregate takes all the cores for its threads, and a per-item
    task still running beside it oversubscribes them. OpenMP threads that spin at their barriers while a
    core is taken made a training step 2-3x slower (benchmarks/bench_train_step.py, docs/benchmarks.md),
    which costs far more than the overlap gains. For the same reason the aggregates run one after another
    there (in list order), as when several sweep rows share one graph."""
    from dask.highlevelgraph import HighLevelGraph, MaterializedLayer

    registry = load_registry(runtime.registry)
    per_item, aggregate = {}, {}
    ids = {task.id for task in tasks}
    barrier = ("items-done",) if not executor.get("address") and any(registry[t.stage].per_item for t in tasks) \
        else ()
    previous_aggregate: tuple = ()
    for task in tasks:
        # an input outside the list is settled already (cached): nothing to wait for
        deps = [f"{stage}-{key}" for stage, key in task.inputs.values() if f"{stage}-{key}" in ids]
        if registry[task.stage].per_item:
            per_item[task.id] = (run_task, task, runtime, *deps)
        else:
            aggregate[task.id] = (run_task, task, runtime, *deps, *barrier, *previous_aggregate)
            if barrier:  # on one machine the aggregates (of several sweep rows) run one at a time: each
                previous_aggregate = (task.id,)  # takes every core
    if barrier:
        per_item["items-done"] = (_items_done, *per_item)
    resources = executor.get("train_resources") or None
    layers = {"per_item": MaterializedLayer(per_item),
              "aggregates": MaterializedLayer(aggregate, annotations={"resources": dict(resources)} if resources else None),
              "collect": MaterializedLayer({"collect": (_collect, *[t.id for t in tasks])})}
    dependencies = {"per_item": set(), "aggregates": {"per_item"}, "collect": {"per_item", "aggregates"}}
    return HighLevelGraph(layers, dependencies)


def _items_done(*records: dict) -> dict:
    """The barrier node: its value is passed to the aggregates' run_task as one more (ignored) upstream."""
    return {"stage": "items-done", "n": len(records)}


def _preload(registry: str, stage_names: tuple[str, ...]) -> float:
    """In a worker: the application's stages (its registry's module), then what they import lazily."""
    return load_registry(registry).preload(stage_names)


def _process_worker_init(registry: str, stage_names: tuple[str, ...], log_queue, level: int, preload_queue,
                         driver_pid: int) -> None:
    """A spawned worker's start: its log records go to the driver (terminal, Hydra's job log), then the imports
    (their seconds to `preload_queue`)."""
    root = logging.getLogger()
    for handler in list(root.handlers):
        root.removeHandler(handler)
    root.addHandler(logging.handlers.QueueHandler(log_queue))
    root.setLevel(level)
    _exit_with_parent(driver_pid)
    preload_queue.put(_preload(registry, stage_names))


def _exit_with_parent(driver_pid: int, interval_s: float = 0.5) -> None:
    """A worker whose driver died (killed, even with SIGKILL) exits within `interval_s` instead of finishing
    its task into the store behind the user's back; its unfinished write stays a temp folder (never read).
    The driver's pid comes from the driver: a worker that the pool was still starting when the driver died
    starts orphaned, and its own first parent would be init, so it would never see a change (and it would
    wait on its call queue forever, as it holds that pipe's write end itself)."""
    if os.getppid() != driver_pid:
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(interval_s)
            if os.getppid() != driver_pid:
                os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


class _DriverLog(logging.Handler):
    """Hands a worker's record to the driver's logger of the same name (and so to the driver's handlers)."""

    def emit(self, record: logging.LogRecord) -> None:
        logger = logging.getLogger(record.name)
        if logger.isEnabledFor(record.levelno):
            logger.handle(record)


def run_tasks(tasks: list[Task], runtime: Runtime, executor: dict, progress: bool = True,
              timings: dict | None = None) -> list[dict]:
    """Plan (pipeline/engine/plan.py: which tasks compute, settled from the store before anything runs), then run
    the graph of the tasks that compute; one record per task, in the order of `tasks`. `timings` (if
    given) receives `plan_seconds` and `preload_seconds`: the workers' module imports before the first
    task (in this process for local executors; the slowest worker for distributed ones; 0 when nothing
    computes: then no executor starts at all)."""
    timings = timings if timings is not None else {}
    runtime = dataclasses.replace(runtime, run_id=uuid.uuid4().hex)
    store = Store(runtime.store_root, runtime.storage_options)
    plan = plan_tasks(tasks, store, verify=runtime.verify, audit=runtime.audit, threads=usable_cores())
    timings["plan_seconds"] = plan.seconds
    computed = {}
    if plan.compute:
        if progress:
            log.info(f"{len(plan.compute)} tasks to compute, {len(tasks) - len(plan.compute)} cached "
                     f"(plan {plan.seconds:.1f} s)")
        registry = load_registry(runtime.registry)
        tracker = StageProgress([t.stage for t in plan.compute],
                                per_item={t.stage for t in plan.compute if registry[t.stage].per_item}) \
            if progress else None
        computed = {(r["stage"], r["key"]): r for r in _run_graph(plan.compute, runtime, executor, tracker, timings)}
    else:
        timings["preload_seconds"] = 0.0
    records = []
    for task in tasks:
        record = plan.cached.get(task.id) or computed[(task.stage, task.key)]
        if task.id in plan.repaired:
            record = {**record, "repaired": plan.repaired[task.id]}
        records.append(record)
    return records


def _run_graph(tasks: list[Task], runtime: Runtime, executor: dict, progress: StageProgress | None,
               timings: dict) -> list[dict]:
    graph = build_graph(tasks, runtime, executor)
    kind = executor.get("name", "threads")
    stage_names = tuple(dict.fromkeys(t.stage for t in tasks))
    if kind == "distributed":
        with open_cluster(executor) as client:
            timings["preload_seconds"] = preload_workers(client, runtime.registry, stage_names)
            return run_on_client(client, graph, progress, retries=int(executor.get("retries") or 0))
    graph = dict(graph)
    workers = local_workers(executor)
    if kind in ("sync", "threads"):  # process workers preload in their initializer
        timings["preload_seconds"] = _preload(runtime.registry, stage_names)
    callbacks = DaskProgress(progress) if progress is not None else contextlib.nullcontext()
    if kind == "sync":
        with _keep_streams(), callbacks:
            return dask.get(graph, "collect")
    if kind == "threads":
        get, pool = dask.threaded.get, concurrent.futures.ThreadPoolExecutor(workers)
    elif kind == "processes":
        get = dask.multiprocessing.get
        context = multiprocessing.get_context("spawn")
        log_queue, preload_queue = context.Queue(), context.Queue()
        listener = logging.handlers.QueueListener(log_queue, _DriverLog())
        listener.start()
        pool = concurrent.futures.ProcessPoolExecutor(
            workers, mp_context=context, initializer=_process_worker_init,
            initargs=(runtime.registry, stage_names, log_queue, logging.getLogger().getEffectiveLevel(),
                      preload_queue, os.getpid()))
    else:
        raise ValueError(f"executor={kind!r} is not one of threads, processes, sync, distributed")
    # the pool starts its worker processes on demand, inside get: they inherit the native pools' thread counts
    spawn_env = worker_environment(native_thread_env(runtime.threads_per_task)) if kind == "processes" \
        else contextlib.nullcontext()
    try:
        with spawn_env, _keep_streams(), callbacks:
            return get(graph, "collect", pool=pool)
    finally:
        # When a task fails, dask raises at once while other tasks are still running: wait for them, so that
        # nothing is cut off mid-read or mid-write by the interpreter's exit (a read cut off at exit looks
        # like a corrupt artifact to the verification of a cached one).
        pool.shutdown(wait=True, cancel_futures=True)
        if kind == "processes":
            listener.stop()  # after the workers: their last records are delivered first
            timings["preload_seconds"] = max(_drain(preload_queue), default=0.0)  # the slowest worker's


def _drain(queue) -> list:
    items = []
    while True:
        try:
            items.append(queue.get(timeout=0.1))
        except Exception:  # queue.Empty: every worker that started has reported
            return items


def stage_summary(records: list[dict]) -> list[str]:
    """One line per stage: how much was computed and how much came from the cache."""
    rows: OrderedDict[str, dict] = OrderedDict()
    for r in records:
        row = rows.setdefault(r["stage"], {"computed": 0, "cached": 0, "seconds": 0.0})
        row[r["status"]] += 1
        row["seconds"] += r["seconds"]
    return [f"{stage:<11} {row['computed']:4d} computed, {row['cached']:4d} cached, {row['seconds']:8.2f} s"
            for stage, row in rows.items()]
