"""The task protocol: how one task runs in a worker (local thread or process, or a dask.distributed
worker) and what it returns. A task computes one artifact unless the store already holds it, with its
torch threads set for the kind of stage it is; plain data in (the Task, the Runtime) and out (a record)."""
from __future__ import annotations

import os
import sys
import time
import traceback
from dataclasses import dataclass, field

from pipeline.graph import Task
from pipeline.plan import task_record
from pipeline.stage import STAGES, RunContext
from pipeline.store import CorruptArtifact, Store

RUN_SPECIFIC_SUFFIX = "_seconds"  # attrs named *_seconds are measurements of this run: manifest, not artifact


class TaskFailed(RuntimeError):
    pass


@dataclass(frozen=True)
class Runtime:
    store_root: str
    device: str
    threads_per_task: int  # torch threads of a per-scene task; 0 = the worker's cores / its thread count
    threads_aggregate: int  # torch threads of train / evaluate; 0 = the worker's cores
    log_dir: str | None
    storage_options: dict = field(default_factory=dict)
    verify: bool = True  # re-hash a cached artifact a computing task reads (a corrupt one is moved aside, recomputed)
    audit: bool = False  # re-hash every cached artifact, read or not (see pipeline/plan.py)
    aggregate_device: str | None = None  # device of train / evaluate (None = device)
    # one per run_tasks call: tasks of one run share the arrays they read (pipeline.store's array cache),
    # verified once; a later run reads (and verifies) them again
    run_id: str | None = None


def local_workers(executor: dict) -> int:
    """Concurrent tasks of a local executor: `n_workers`, null meaning one per core for processes (one for
    the others: sync runs one task at a time, and threads share one interpreter's GIL)."""
    if executor.get("n_workers") is not None:
        return int(executor["n_workers"])
    return (os.cpu_count() or 1) if executor.get("name") == "processes" else 1


def thread_counts(executor: dict) -> dict:
    """Torch threads per task, so that concurrent tasks share the cores instead of oversubscribing them."""
    cores = os.cpu_count() or 1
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


def _set_threads(n: int) -> None:
    import torch

    if torch.get_num_threads() != n:
        torch.set_num_threads(n)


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


def _threads(runtime: Runtime, per_scene: bool) -> int:
    n = runtime.threads_per_task if per_scene else runtime.threads_aggregate
    if n > 0:
        return n
    cores = os.cpu_count() or 1
    if not per_scene:
        return cores
    worker = _current_worker()
    return 1 if worker is None else max(1, cores // worker.state.nthreads)


def run_task(task: Task, runtime: Runtime, *upstream: dict) -> dict:
    """Compute one artifact unless the store already holds it. Runs in a worker; plain data in and out.

    The plan (pipeline/plan.py) sends here only the tasks it found missing or corrupt, so the cheap check
    below finds nothing, unless another run on the same store wrote the artifact since (then it is used)."""
    import pipeline.stages  # noqa: F401  (registers the stages in worker processes)

    store = Store(runtime.store_root, runtime.storage_options, cache_scope=runtime.run_id)
    start = time.perf_counter()
    record = task_record(task, store)
    worker = _worker_address()
    if worker is not None:
        record["worker"] = worker
    where = f"stage {task.stage!r}" + (f" ({task.split} scene {task.scene})" if task.split else "")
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
    stage = STAGES[task.stage]
    threads = _threads(runtime, stage.per_scene)
    _set_threads(threads)
    log_dir = os.path.join(runtime.log_dir, task.stage, task.key[:16]) if runtime.log_dir else None
    device = runtime.device if stage.per_scene or not runtime.aggregate_device else runtime.aggregate_device
    work_dir = store.work_dir(task.stage, task.key) if stage.resumable else None
    context = RunContext(device=device, num_threads=threads, log_dir=log_dir,
                         work_dir=None if work_dir is None else str(work_dir))
    try:
        inputs = {name: store.open(stage_name, key) for name, (stage_name, key) in task.inputs.items()}
        output = stage.fn(task.params, inputs, context)
        timings = {k: v for k, v in output.attrs.items() if k.endswith(RUN_SPECIFIC_SUFFIX)}
        if timings:  # keep the artifact a function of its key alone: timings go to the manifest
            output = type(output)(output.arrays, {k: v for k, v in output.attrs.items() if k not in timings})
            record["timings"] = timings
        output = type(output)(output.arrays, output.attrs, {**stage.dimension_names(output.arrays), **output.dims})
        attrs = {"stage": task.stage, "key": task.key, "version": stage.version, "params": task.params,
                 "inputs": {name: key for name, (_, key) in task.inputs.items()}}
        if task.split is not None:
            attrs.update(split=task.split, scene_index=task.scene)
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
