"""`sweep_rows=shared`: the rows of a Hydra multirun run together, as one graph over one store and one
executor (one dask cluster with executor=distributed).

Each row's job validates its config and builds its tasks (`defer`); the sweep's end
(pipeline.sweep.SweepSummary) calls `run_deferred`, which merges the rows' tasks (a task that several
rows share, e.g. the scenes and labels of a model and its baselines, is one node, computed once), runs
the graph, and writes every row's manifest and status as its own run would. In a row's manifest a shared
artifact is "computed" in the first row that lists it and "cached" (with `computed_by_row`) in the
others. On one machine the rows' train / evaluate tasks run one at a time (pipeline.engine.execute.build_graph
chains them: each takes every core), while their label tasks share the pool.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass

log = logging.getLogger("pipeline.sweep")


@dataclass
class DeferredRow:
    prepared: object  # pipeline.__main__.PreparedRun
    num: int
    overrides: list[str]
    started: float  # time.perf_counter() when the row's job began


_ROWS: list[DeferredRow] = []


def defer(prepared, num: int, overrides: list[str], started: float) -> None:
    _ROWS.append(DeferredRow(prepared, num, overrides, started))


def pending() -> int:
    return len(_ROWS)


def _shared_settings(config: dict) -> tuple:
    return (config["store"]["root"], repr(config["executor"]), str(config["device"]))


def merge_tasks(task_lists: list[list]) -> list:
    """One list of the rows' tasks, each task once (by id), in an order where every task follows its inputs:
    each row's list is in dependency order, and a task keeps the place where it first appears."""
    seen, merged = set(), []
    for tasks in task_lists:
        for task in tasks:
            if task.id not in seen:
                seen.add(task.id)
                merged.append(task)
    return merged


def run_deferred() -> None:
    """Run every deferred row's tasks as one graph; write each row's manifest and row status."""
    from pipeline.__main__ import EXIT_CRASH, EXIT_ERROR, EXPECTED_ERRORS, finish, write_row_status
    from pipeline.engine.execute import run_tasks
    from pipeline.engine.plan import task_record

    rows = list(_ROWS)
    _ROWS.clear()
    if not rows:
        return
    first = rows[0].prepared.config
    runnable = []
    for row in rows:
        if _shared_settings(row.prepared.config) != _shared_settings(first):
            write_row_status(row.prepared.run_dir, row.num, row.overrides, "failed", time.perf_counter() - row.started,
                             error=f"sweep_rows=shared: row {row.num}'s store.root, executor or device differs from "
                                   f"row {rows[0].num}'s (one graph runs every row): run it apart",
                             exit_status=EXIT_ERROR)
        else:
            runnable.append(row)
    if not runnable:
        return
    merged = merge_tasks([row.prepared.tasks for row in runnable])
    n_listed = sum(len(row.prepared.tasks) for row in runnable)
    log.info(f"sweep_rows=shared: {len(runnable)} rows, {len(merged)} tasks ({n_listed - len(merged)} shared "
             f"between rows) in one graph")
    started = time.perf_counter()
    timings: dict = {}
    try:
        records = run_tasks(merged, runnable[0].prepared.runtime, first["executor"],
                            progress=bool(first.get("progress", True)), timings=timings)
    except Exception as err:
        status = EXIT_ERROR if isinstance(err, EXPECTED_ERRORS) else EXIT_CRASH
        print(f"error: sweep_rows=shared: the rows' graph failed: {err}", flush=True)
        for row in runnable:
            write_row_status(row.prepared.run_dir, row.num, row.overrides, "failed",
                             time.perf_counter() - row.started, error=f"{type(err).__name__}: {err}",
                             exit_status=status)
        return
    seconds = time.perf_counter() - started
    by_id = {f"{r['stage']}-{r['key']}": r for r in records}
    computed_by: dict[str, int] = {}
    timings["shared_graph"] = {"rows": len(runnable), "tasks": len(merged), "tasks_listed": n_listed}
    for row in runnable:
        row_records = []
        for task in row.prepared.tasks:
            done = by_id[task.id]
            record = {**task_record(task, row.prepared.store), "status": done["status"], "seconds": done["seconds"]}
            record.update({k: v for k, v in done.items() if k in ("worker", "repaired", "timings")})
            if done["status"] == "computed":
                if task.id in computed_by:
                    record.update(status="cached", seconds=0.0, computed_by_row=computed_by[task.id])
                else:
                    computed_by[task.id] = row.num
            row_records.append(record)
        finish(row.prepared, row_records, dict(timings), seconds)
        write_row_status(row.prepared.run_dir, row.num, row.overrides, "ok", time.perf_counter() - row.started)
