"""Run the task list as one Dask graph: on a local scheduler (threads, processes, sync) or on a
dask.distributed cluster (a LocalCluster of processes, or an existing scheduler), one record per task."""
from __future__ import annotations

import concurrent.futures
import contextlib
import dataclasses
import multiprocessing
import logging
import os
import sys
import time
import traceback
import uuid
from collections import OrderedDict
from dataclasses import dataclass, field

import dask
import dask.multiprocessing
import dask.threaded

from pipeline.graph import Task
from pipeline.plan import plan_tasks, task_record
from pipeline.progress import DaskProgress, StageProgress
from pipeline.stage import STAGES, RunContext
from pipeline.store import CorruptArtifact, Store

log = logging.getLogger("pipeline.run")

RUN_SPECIFIC_SUFFIX = "_seconds"  # attrs named *_seconds are measurements of this run: manifest, not artifact


class TaskFailed(RuntimeError):
    pass


class ExecutorError(RuntimeError):
    """The executor could not start, or its cluster cannot run this graph (named, before any task runs)."""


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
    slots = int(executor.get("n_workers") or 1)
    return {"threads_per_task": max(1, cores // slots), "threads_aggregate": cores}


def _set_threads(n: int) -> None:
    import torch

    if torch.get_num_threads() != n:
        torch.set_num_threads(n)


def _worker_address() -> str | None:
    """The dask.distributed worker running this task (None under a local scheduler)."""
    if "distributed" not in sys.modules:  # no worker without it; importing it costs ~0.3 s in a local run
        return None
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return None


def _threads(runtime: Runtime, per_scene: bool) -> int:
    n = runtime.threads_per_task if per_scene else runtime.threads_aggregate
    if n > 0:
        return n
    cores = os.cpu_count() or 1
    if not per_scene:
        return cores
    try:
        from distributed import get_worker

        return max(1, cores // get_worker().state.nthreads)
    except (ImportError, ValueError):
        return 1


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


@contextlib.contextmanager
def _keep_streams():
    """Undo any sys.stdout / sys.stderr swap that tasks run in this process leaked (see _real_stderr)."""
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
    tasks (train, evaluate) sit in their own layer, annotated with `executor.train_resources`
    (dask.distributed routes them to a worker that offers those resources).

    On one machine (every executor but a joined cluster, `executor.address`) the aggregates also wait for
    every per-scene task ("labels-done"): train takes all the cores for its torch threads, and a labelling
    task still running beside it (a val or test scene) oversubscribes them. OpenMP threads that spin at
    their barriers while a core is taken made a training step 2-3x slower (benchmarks/bench_train_step.py,
    docs/benchmarks.md), which costs far more than the overlap gains. For the same reason the aggregates
    run one after another there (in list order), as when several sweep rows share one graph."""
    from dask.highlevelgraph import HighLevelGraph, MaterializedLayer

    per_scene, aggregate = {}, {}
    ids = {task.id for task in tasks}
    barrier = ("labels-done",) if not executor.get("address") and any(STAGES[t.stage].per_scene for t in tasks) \
        else ()
    previous_aggregate: tuple = ()
    for task in tasks:
        # an input outside the list is settled already (cached): nothing to wait for
        deps = [f"{stage}-{key}" for stage, key in task.inputs.values() if f"{stage}-{key}" in ids]
        if STAGES[task.stage].per_scene:
            per_scene[task.id] = (run_task, task, runtime, *deps)
        else:
            aggregate[task.id] = (run_task, task, runtime, *deps, *barrier, *previous_aggregate)
            if barrier:  # on one machine the aggregates (of several sweep rows) run one at a time: each
                previous_aggregate = (task.id,)  # takes every core
    if barrier:
        per_scene["labels-done"] = (_labels_done, *per_scene)
    resources = executor.get("train_resources") or None
    layers = {"labels": MaterializedLayer(per_scene),
              "aggregates": MaterializedLayer(aggregate, annotations={"resources": dict(resources)} if resources else None),
              "collect": MaterializedLayer({"collect": (_collect, *[t.id for t in tasks])})}
    dependencies = {"labels": set(), "aggregates": {"labels"}, "collect": {"labels", "aggregates"}}
    return HighLevelGraph(layers, dependencies)


def _labels_done(*records: dict) -> dict:
    """The barrier node: its value is passed to the aggregates' run_task as one more (ignored) upstream."""
    return {"stage": "labels-done", "n": len(records)}


def _preload(stage_names: tuple[str, ...]) -> float:
    import pipeline.stages  # noqa: F401  (registers the stages in worker processes)
    from pipeline.stage import preload

    return preload(stage_names)


def run_tasks(tasks: list[Task], runtime: Runtime, executor: dict, progress: bool = True,
              timings: dict | None = None) -> list[dict]:
    """Plan (pipeline/plan.py: which tasks compute, settled from the store before anything runs), then run
    the graph of the tasks that compute; one record per task, in the order of `tasks`. `timings` (if
    given) receives `plan_seconds` and `preload_seconds`: the workers' module imports before the first
    task (in this process for local executors; the slowest worker for distributed ones; 0 when nothing
    computes: then no executor starts at all)."""
    timings = timings if timings is not None else {}
    runtime = dataclasses.replace(runtime, run_id=uuid.uuid4().hex)
    store = Store(runtime.store_root, runtime.storage_options)
    plan = plan_tasks(tasks, store, verify=runtime.verify, audit=runtime.audit, threads=os.cpu_count() or 1)
    timings["plan_seconds"] = plan.seconds
    computed = {}
    if plan.compute:
        if progress:
            log.info(f"{len(plan.compute)} tasks to compute, {len(tasks) - len(plan.compute)} cached "
                     f"(plan {plan.seconds:.1f} s)")
        tracker = StageProgress([t.stage for t in plan.compute],
                                per_scene={t.stage for t in plan.compute if STAGES[t.stage].per_scene}) \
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
            timings["preload_seconds"] = preload_workers(client, stage_names)
            return run_on_client(client, graph, progress, retries=int(executor.get("retries") or 0))
    graph = dict(graph)
    workers = int(executor.get("n_workers") or 1)
    if kind in ("sync", "threads"):  # process workers preload in their initializer
        timings["preload_seconds"] = _preload(stage_names)
    callbacks = DaskProgress(progress) if progress is not None else contextlib.nullcontext()
    if kind == "sync":
        with _keep_streams(), callbacks:
            return dask.get(graph, "collect")
    if kind == "threads":
        get, pool = dask.threaded.get, concurrent.futures.ThreadPoolExecutor(workers)
    elif kind == "processes":
        get = dask.multiprocessing.get
        pool = concurrent.futures.ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                                                      initializer=_preload, initargs=(stage_names,))
    else:
        raise ValueError(f"executor={kind!r} is not one of threads, processes, sync, distributed")
    try:
        with _keep_streams(), callbacks:
            return get(graph, "collect", pool=pool)
    finally:
        # When a task fails, dask raises at once while other tasks are still running: wait for them, so that
        # nothing is cut off mid-read or mid-write by the interpreter's exit (a read cut off at exit looks
        # like a corrupt artifact to the verification of a cached one).
        pool.shutdown(wait=True, cancel_futures=True)


# ---------------------------------------------------------------- dask.distributed


@contextlib.contextmanager
def open_cluster(executor: dict):
    """A distributed Client: joined to `executor.address`, or to a LocalCluster of processes started here
    (closed on exit). Prints the dashboard address; checks that some worker offers `train_resources`."""
    try:
        from distributed import Client, LocalCluster
    except ImportError as err:  # pragma: no cover - a declared dependency
        raise ExecutorError(f"executor=distributed needs dask.distributed: {err}") from err
    address = executor.get("address")
    timeout = float(executor.get("connect_timeout_s") or 30)
    cluster = None
    quiet = _QuietDistributed()
    try:
        if address:
            try:
                client = Client(address, timeout=timeout)
            except (OSError, TimeoutError) as err:
                raise ExecutorError(f"executor.address={address!r}: cannot reach the scheduler: {err}") from err
        else:
            dashboard = executor.get("dashboard_address")
            # the scheduler runs in this process: how often a task is rescheduled after its worker died
            with dask.config.set({"distributed.scheduler.allowed-failures": int(executor.get("allowed_failures", 3))}):
                cluster = LocalCluster(n_workers=int(executor.get("n_workers") or 1),
                                       threads_per_worker=int(executor.get("threads_per_worker") or 1),
                                       processes=True, host=executor.get("host") or "127.0.0.1",
                                       dashboard_address=dashboard if dashboard is not None else ":0",
                                       memory_limit=executor.get("memory_limit", "auto"),
                                       resources=executor.get("worker_resources") or None,
                                       silence_logs=logging.WARNING)
            client = Client(cluster, timeout=timeout)
    except ExecutorError:
        raise
    except Exception as err:
        if cluster is not None:
            cluster.close()
        raise ExecutorError(f"executor=distributed: could not start a LocalCluster: {err}") from err
    try:
        _announce(client, address)
        _check_resources(client, executor, timeout)
        yield client
    finally:
        quiet.closing()
        client.close()
        if cluster is not None:
            cluster.close()
        quiet.restore()


class _QuietDistributed:
    """distributed logs every connection at INFO (Hydra shows INFO): keep warnings, and at shutdown drop the
    nanny's benign "still alive after 4.0 seconds, killing" about worker processes slow to exit."""

    def __init__(self):
        self.loggers = {name: logging.getLogger(name) for name in ("distributed", "distributed.nanny")}
        self.levels = {name: lg.level for name, lg in self.loggers.items()}
        self.loggers["distributed"].setLevel(logging.WARNING)

    def closing(self) -> None:
        self.loggers["distributed.nanny"].setLevel(logging.ERROR)

    def restore(self) -> None:
        for name, lg in self.loggers.items():
            lg.setLevel(self.levels[name])


def _announce(client, address) -> None:
    link = client.dashboard_link
    try:
        import bokeh  # noqa: F401

        served = ""
    except ImportError:
        served = " (diagnostic pages need bokeh>=3.1 on the scheduler)"
    where = f"scheduler {address}" if address else f"LocalCluster at {client.scheduler.address}"
    log.info(f"dask: {where}, dashboard {link}{served}")


def _check_resources(client, executor: dict, timeout: float) -> None:
    """Fail now, not hang, when no worker can run train/evaluate."""
    wanted = executor.get("train_resources") or {}
    try:
        client.wait_for_workers(1, timeout=timeout)
    except (TimeoutError, OSError) as err:
        raise ExecutorError(f"executor=distributed: no worker joined the scheduler within {timeout:g} s") from err
    if not wanted:
        return
    workers = client.scheduler_info(n_workers=-1)["workers"] if _accepts_n_workers(client) else \
        client.scheduler_info()["workers"]
    for info in workers.values():
        offered = info.get("resources") or {}
        if all(offered.get(name, 0) >= amount for name, amount in wanted.items()):
            return
    offered = {addr: info.get("resources") or {} for addr, info in workers.items()}
    raise ExecutorError(f"executor.train_resources={dict(wanted)!r}: no worker offers them (workers offer "
                        f"{offered}); start one with `dask worker ... --resources "
                        f"\"{' '.join(f'{k}={v}' for k, v in wanted.items())}\"`")


def _accepts_n_workers(client) -> bool:
    import inspect

    return "n_workers" in inspect.signature(client.scheduler_info).parameters


def preload_workers(client, stage_names: tuple[str, ...]) -> float:
    """Register the preload plugin (it runs on the workers connected now and on every later one); returns
    the slowest worker's import seconds."""
    from pipeline.worker_plugin import PRELOAD_PLUGIN, PreloadPlugin, preload_seconds

    client.register_plugin(PreloadPlugin(stage_names), name=PRELOAD_PLUGIN)
    return max(client.run(preload_seconds).values(), default=0.0)


def run_on_client(client, graph, progress: StageProgress | None = None, retries: int = 0) -> list[dict]:
    """Run the graph; `retries`: how often a task that raised is run again (a task whose worker died is
    rescheduled by the scheduler itself, up to distributed.scheduler.allowed-failures times)."""
    from distributed import KilledWorker, as_completed

    task_keys = [k for k in dict(graph) if k not in ("collect", "labels-done")] if progress is not None else []
    futures = client.get(graph, [*task_keys, "collect"], sync=False, retries=retries or None)
    try:
        if progress is not None:
            stage_of = {k: k.split("-", 1)[0] for k in task_keys}  # task ids are "<stage>-<key>"
            for future in as_completed(futures[:-1]):
                if future.status == "finished":
                    progress.task_done(stage_of[future.key])
                else:
                    break  # an error: gather below raises it
            progress.emit()
        records = client.gather(futures[-1])
        return records
    except KilledWorker as err:
        raise TaskFailed(f"task {err.task!r} killed its worker too often ({err}): see the worker logs") from err
    finally:
        for future in futures:
            future.release()


def stage_summary(records: list[dict]) -> list[str]:
    """One line per stage: how much was computed and how much came from the cache."""
    rows: OrderedDict[str, dict] = OrderedDict()
    for r in records:
        row = rows.setdefault(r["stage"], {"computed": 0, "cached": 0, "seconds": 0.0})
        row[r["status"]] += 1
        row["seconds"] += r["seconds"]
    return [f"{stage:<11} {row['computed']:4d} computed, {row['cached']:4d} cached, {row['seconds']:8.2f} s"
            for stage, row in rows.items()]
