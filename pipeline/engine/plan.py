"""Which tasks of a run compute, decided before anything runs, from the store alone.

Every task's artifact is needed (the manifest names each one, and the final aggregates need the rest),
so a missing or incomplete artifact is computed. A cached artifact that no computing task reads is
trusted on a cheap check (`Store.check`: its metadata, no array read), so a fully cached re-run opens no
array at all. A cached artifact that a computing task reads is re-hashed first (`store.verify`): a corrupt
one is moved aside and computed too, and then its own inputs are read, so they are verified in the next
wave, until a wave finds nothing new (at most the DAG's depth). `store.audit` re-hashes every cached
artifact instead (the old behaviour: a full check of the store, ~30 ms per artifact).

Verification runs here in the driver, on a few threads (hashing and zarr's codecs release the GIL), not
in the workers: a failure changes which tasks compute, and the graph must be known before it starts."""
from __future__ import annotations

import concurrent.futures
import sys
import time
from dataclasses import dataclass, field

from pipeline.engine.graph import Task
from pipeline.engine.store import Store


@dataclass
class Plan:
    compute: list[Task]  # in the run's (topological) order
    cached: dict[str, dict]  # task id -> its manifest record ("cached", seconds = its check's time)
    repaired: dict[str, list[str]] = field(default_factory=dict)  # task id -> what was wrong (moved aside)
    verified: set[str] = field(default_factory=set)  # ids of cached artifacts whose arrays were re-hashed
    seconds: float = 0.0


def task_record(task: Task, store: Store) -> dict:
    """A manifest row's identity fields (status and seconds are added by whoever settles the task)."""
    return {"stage": task.stage, "key": task.key, "path": str(store.path(task.stage, task.key)), **task.labels}


def _warn_corrupt(store: Store, task: Task, problems: list[str]) -> None:
    moved = store.quarantine(task.stage, task.key)
    print(f"warning: {store.path(task.stage, task.key)} is corrupt ({'; '.join(problems)}); "
          f"moved aside to {moved}, recomputing", file=sys.__stderr__ or sys.stderr, flush=True)


def plan_tasks(tasks: list[Task], store: Store, verify: bool = True, audit: bool = False,
               threads: int = 2) -> Plan:
    """Settle every task as cached or to compute (see the module's docstring). Quarantines the corrupt
    artifacts it finds. With verify=False nothing is re-hashed here; a computing task still checks every
    array it loads and refuses altered bytes (CorruptArtifact)."""
    started = time.perf_counter()
    by_id = {t.id: t for t in tasks}
    compute: set[str] = set()
    repaired: dict[str, list[str]] = {}
    seconds: dict[str, float] = {}
    for task in tasks:
        t0 = time.perf_counter()
        problems = store.check(task.stage, task.key)
        seconds[task.id] = time.perf_counter() - t0
        if problems is None:
            compute.add(task.id)
        elif problems:
            _warn_corrupt(store, task, problems)
            repaired[task.id] = problems
            compute.add(task.id)
    verified: set[str] = set()

    def rehash(task: Task) -> tuple[Task, list[str], float]:
        t0 = time.perf_counter()
        problems = store.problems(task.stage, task.key, full=True)
        return task, problems, time.perf_counter() - t0

    wave = [t for t in tasks if t.id not in compute] if audit else None
    with concurrent.futures.ThreadPoolExecutor(max(1, threads)) as pool:
        while verify or audit:
            if wave is None:  # the cached inputs of computing tasks, not yet re-hashed
                wanted = {f"{stage}-{key}" for tid in compute for stage, key in by_id[tid].inputs.values()}
                wave = [t for t in tasks if t.id in wanted and t.id not in compute and t.id not in verified]
            if not wave:
                break
            for task, problems, spent in pool.map(rehash, wave):
                verified.add(task.id)
                seconds[task.id] += spent
                if problems:
                    _warn_corrupt(store, task, problems)
                    repaired[task.id] = problems
                    compute.add(task.id)
            wave = None
    cached = {t.id: {**task_record(t, store), "status": "cached", "seconds": seconds[t.id]}
              for t in tasks if t.id not in compute}
    return Plan([t for t in tasks if t.id in compute], cached, repaired, verified - compute,
                time.perf_counter() - started)
