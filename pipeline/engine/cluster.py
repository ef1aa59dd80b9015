"""dask.distributed: a Client joined to a scheduler or to a LocalCluster started here, the workers'
preload, and running the graph on it with retries and progress."""
from __future__ import annotations

import contextlib
import logging

import dask

from pipeline.engine.progress import StageProgress
from pipeline.engine.task import TaskFailed, native_thread_env, thread_counts

log = logging.getLogger("pipeline.run")


class ExecutorError(RuntimeError):
    """The executor could not start, or its cluster cannot run this graph (named, before any task runs)."""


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
                                       silence_logs=logging.WARNING,
                                       # each nanny's worker process: the native pools at its tasks' thread count
                                       env=native_thread_env(thread_counts(executor)["threads_per_task"]))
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
    """Fail now, not hang, when no worker can run the aggregate tasks."""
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


def preload_workers(client, registry: str, stage_names: tuple[str, ...]) -> float:
    """Register the preload plugin (it runs on the workers connected now and on every later one); returns
    the slowest worker's import seconds."""
    from pipeline.engine.worker_plugin import PRELOAD_PLUGIN, PreloadPlugin, preload_seconds

    client.register_plugin(PreloadPlugin(registry, stage_names), name=PRELOAD_PLUGIN)
    return max(client.run(preload_seconds).values(), default=0.0)


def run_on_client(client, graph, progress: StageProgress | None = None, retries: int = 0) -> list[dict]:
    """Run the graph; `retries`: how often a task that raised is run again (a task whose worker died is
    rescheduled by the scheduler itself, up to distributed.scheduler.allowed-failures times)."""
    from distributed import KilledWorker, as_completed

    task_keys = [k for k in dict(graph) if k not in ("collect", "items-done")] if progress is not None else []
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
