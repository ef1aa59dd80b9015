"""The task protocol: how one task runs in a worker (local thread or process, or a dask.distributed
worker) and what it returns. A task computes one artifact unless the store already holds it, with its
thread count set for the kind of stage it is (the registry's thread hook); plain data in (the Task, the
Runtime) and out (a record)."""
from __future__ import annotations

import contextlib
import json
import os
import sys
import time
import traceback
from dataclasses import dataclass, field

from pipeline.engine.graph import Task
from pipeline.engine.keys import canonical_json
from pipeline.engine.plan import task_record
from pipeline.engine.stage import RunContext, load_registry
from pipeline.engine.store import CorruptArtifact, Store

RUN_SPECIFIC_SUFFIX = "_seconds"  # attrs named *_seconds are measurements of this run: manifest, not artifact


class TaskFailed(RuntimeError):
    pass


@dataclass(frozen=True)
class Runtime:
    store_root: str
    device: str
    threads_per_task: int  # threads of a per-item task; 0 = the worker's cores / its thread count
    threads_aggregate: int  # threads of an aggregate task; 0 = the worker's cores
    log_dir: str | None
    storage_options: dict = field(default_factory=dict)
    verify: bool = True  # re-hash a cached artifact a computing task reads (a corrupt one is moved aside, recomputed)
    audit: bool = False  # re-hash every cached artifact, read or not (see pipeline/engine/plan.py)
    aggregate_device: str | None = None  # device of the aggregate tasks (None = device)
    # one per run_tasks call: tasks of one run share the arrays they read (pipeline.engine.store's array cache),
    # verified once; a later run reads (and verifies) them again
    run_id: str | None = None
    registry: str = ""  # "module:attribute" of the application's Registry, imported by every worker


def usable_cores() -> int:
    """The cores this process may run on: its CPU affinity (taskset, a cpuset of a container or a batch
    scheduler) where the platform has one, else every core of the machine."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except (AttributeError, OSError):  # macOS and Windows have no affinity call
        return os.cpu_count() or 1


# Native thread pools that take their size from the environment when their library loads (numpy's and scipy's
# OpenBLAS). Left alone, each worker process's pool has a thread per core, and those threads spin on the cores of
# the other workers' tasks (the path stage in process: 0.16 s a task with 0.27 s of CPU, 0.15 s with 0.15 at one
# thread; beside another task, both 10-26% faster with one; docs/benchmarks.md, session 34). Worker processes get
# the task's thread count instead, as torch gets it from the registry's thread hook.
NATIVE_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS",)


def native_thread_env(threads: int) -> dict[str, str]:
    """NATIVE_THREAD_VARIABLES at `threads` for worker processes, less those this process's environment sets
    already (the user's choice stands)."""
    return {name: str(max(1, int(threads))) for name in NATIVE_THREAD_VARIABLES if name not in os.environ}


@contextlib.contextmanager
def worker_environment(env: dict[str, str]):
    """os.environ with `env` added while worker processes start (they inherit it); restored on exit."""
    os.environ.update(env)
    try:
        yield
    finally:
        for name in env:
            os.environ.pop(name, None)


def local_workers(executor: dict) -> int:
    """Concurrent tasks of a local executor: `n_workers`, null meaning one per core for processes (one for
    the others: sync runs one task at a time, and threads share one interpreter's GIL)."""
    if executor.get("n_workers") is not None:
        return int(executor["n_workers"])
    return usable_cores() if executor.get("name") == "processes" else 1


def thread_counts(executor: dict) -> dict:
    """Threads per task (the registry's thread hook sets them), so that concurrent tasks share the cores instead of oversubscribing them."""
    cores = usable_cores()
    kind = executor.get("name", "threads")
    if kind == "distributed":
        if executor.get("address"):  # workers elsewhere: each resolves against its own cores
            auto = {"threads_per_task": 0, "threads_aggregate": 0}
        else:
            slots = int(executor.get("n_workers") or 1) * int(executor.get("threads_per_worker") or 1)
            auto = {"threads_per_task": max(1, cores // slots), "threads_aggregate": cores}
        return {"threads_per_task": int(executor.get("task_threads") or auto["threads_per_task"]),
                "threads_aggregate": int(executor.get("train_threads") or auto["threads_aggregate"])}
    slots = local_workers(executor)
    return {"threads_per_task": max(1, cores // slots), "threads_aggregate": cores}


def _current_worker():
    """The dask.distributed worker running this task (None under a local scheduler)."""
    if "distributed" not in sys.modules:  # no worker without it; importing it costs ~0.3 s in a local run
        return None
    try:
        from distributed import get_worker

        return get_worker()
    except (ImportError, ValueError):
        return None


def _worker_address() -> str | None:
    worker = _current_worker()
    return None if worker is None else worker.address


def _threads(runtime: Runtime, per_item: bool) -> int:
    n = runtime.threads_per_task if per_item else runtime.threads_aggregate
    if n > 0:
        return n
    cores = usable_cores()
    if not per_item:
        return cores
    worker = _current_worker()
    return 1 if worker is None else max(1, cores // worker.state.nthreads)


def run_task(task: Task, runtime: Runtime, *upstream: dict) -> dict:
    """Compute one artifact unless the store already holds it. Runs in a worker; plain data in and out.

    The plan (pipeline/engine/plan.py) sends here only the tasks it found missing or corrupt, so the cheap check
    below finds nothing, unless another run on the same store wrote the artifact since (then it is used)."""
    registry = load_registry(runtime.registry)  # imports the application's stages in a fresh worker
    store = Store(runtime.store_root, runtime.storage_options, cache_scope=runtime.run_id)
    start = time.perf_counter()
    record = task_record(task, store)
    worker = _worker_address()
    if worker is not None:
        record["worker"] = worker
    where = f"stage {task.stage!r}" + (f" ({task.item})" if task.item else "")
    try:
        problems = store.check(task.stage, task.key)
        if problems == []:
            return {**record, "status": "cached", "seconds": time.perf_counter() - start}
        if problems:
            moved = store.quarantine(task.stage, task.key)
            print(f"warning: {store.path(task.stage, task.key)} is corrupt ({'; '.join(problems)}); "
                  f"moved aside to {moved}, recomputing", file=_real_stderr(), flush=True)
            record["repaired"] = problems
    except Exception as err:  # an incompatible store format, an unreachable store
        detail = "".join(traceback.format_exception_only(type(err), err)).strip()
        raise TaskFailed(f"{where}: {detail}") from err
    stage = registry[task.stage]
    threads = _threads(runtime, stage.per_item)
    if registry.thread_hook is not None:
        registry.thread_hook(threads)
    log_dir = os.path.join(runtime.log_dir, task.stage, task.key[:16]) if runtime.log_dir else None
    device = runtime.device if stage.per_item or not runtime.aggregate_device else runtime.aggregate_device
    work_dir = store.work_dir(task.stage, task.key) if stage.resumable else None
    context = RunContext(device=device, num_threads=threads, log_dir=log_dir,
                         work_dir=None if work_dir is None else str(work_dir))
    # A resumable task keeps work under its key: two runs on one store must not both resume from (and then
    # drop) the same checkpoints, so the second waits for the first and then finds its artifact.
    with store.work_lock(task.stage, task.key) if work_dir is not None else contextlib.nullcontext():
        if work_dir is not None and store.check(task.stage, task.key) == []:
            store.drop_work_dir(task.stage, task.key)  # made again above, after the other run dropped it
            return {**record, "status": "cached", "seconds": time.perf_counter() - start}
        try:
            inputs = {name: store.open(stage_name, key) for name, (stage_name, key) in task.inputs.items()}
            output = stage.fn(task.params, inputs, context)
            timings = {k: v for k, v in output.attrs.items() if k.endswith(RUN_SPECIFIC_SUFFIX)}
            if timings:  # keep the artifact a function of its key alone: timings go to the manifest
                output = type(output)(output.arrays, {k: v for k, v in output.attrs.items() if k not in timings})
                record["timings"] = timings
            output = type(output)(output.arrays, output.attrs, {**stage.dimension_names(output.arrays), **output.dims})
            # params in the key's canonical (sorted) order: the bytes do not depend on how the config was composed
            attrs = {"stage": task.stage, "key": task.key, "version": stage.version,
                     "params": json.loads(canonical_json(task.params)),
                     "inputs": {name: key for name, (_, key) in task.inputs.items()}}
            attrs.update(task.artifact_attrs)
            store.write(task.stage, task.key, output, attrs)
            if work_dir is not None:
                store.drop_work_dir(task.stage, task.key)
        except TaskFailed:
            raise
        except CorruptArtifact as err:
            # With verify the plan re-hashed this input before the run: it changed since (another writer)
            hint = "run again to recompute it" if runtime.verify else "run with store.verify=true to recompute it"
            raise TaskFailed(f"{where} refused a corrupt input: {err}; {hint}, or delete it") from err
        except Exception as err:
            detail = "".join(traceback.format_exception_only(type(err), err)).strip()
            raise TaskFailed(f"{where} failed: {detail}") from err
    return {**record, "status": "computed", "seconds": time.perf_counter() - start}


def _real_stderr():
    """The process's stderr: stage code run in threads may have left sys.stderr swapped (contextlib.redirect_*
    is not thread-safe), and a warning must not vanish into someone's StringIO."""
    return sys.__stderr__ or sys.stderr
