"""Progress of a run as log lines (logger "pipeline.progress"): Hydra sends them to the terminal and to
the job's log file. One line at most every `interval_s`: per-stage counts done/total, and an ETA for the
per-item tasks from their rate so far; aggregates are counted as they
finish (a stage may log lines of its own, e.g. one per training epoch).

The interval is short on a terminal and longer elsewhere (a log file needs a line every few seconds, not
a redraw every half second)."""
from __future__ import annotations

import logging
import sys
import time
from collections import OrderedDict

from dask.callbacks import Callback

log = logging.getLogger("pipeline.progress")
TERMINAL_INTERVAL_S = 2.0
FILE_INTERVAL_S = 10.0


def default_interval() -> float:
    stream = sys.stdout
    return TERMINAL_INTERVAL_S if hasattr(stream, "isatty") and stream.isatty() else FILE_INTERVAL_S


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    if seconds < 60:
        return f"{seconds}s"
    minutes, seconds = divmod(seconds, 60)
    if minutes < 60:
        return f"{minutes}m{seconds:02d}s"
    hours, minutes = divmod(minutes, 60)
    return f"{hours}h{minutes:02d}m"


class StageProgress:
    """Counts finished tasks per stage; `line()` is what gets logged."""

    def __init__(self, stages: list[str], per_item: set[str], interval_s: float | None = None,
                 clock=time.monotonic):
        self.total: OrderedDict[str, int] = OrderedDict()
        for stage in stages:
            self.total[stage] = self.total.get(stage, 0) + 1
        self.done = {stage: 0 for stage in self.total}
        self.per_item = set(per_item) & set(self.total)
        self.interval_s = default_interval() if interval_s is None else float(interval_s)
        self.clock = clock
        self.started = clock()
        self.last_logged = self.started
        self.lines = 0

    def task_done(self, stage: str) -> None:
        if stage not in self.done:
            return  # the barrier or the collect node
        self.done[stage] += 1
        now = self.clock()
        if now - self.last_logged >= self.interval_s:
            self.emit(now)

    def emit(self, now: float | None = None) -> None:
        now = self.clock() if now is None else now
        self.last_logged = now
        self.lines += 1
        log.info(self.line(now))

    def line(self, now: float | None = None) -> str:
        now = self.clock() if now is None else now
        elapsed = now - self.started
        counts = " ".join(f"{stage} {self.done[stage]}/{n}" for stage, n in self.total.items())
        item_total = sum(self.total[s] for s in self.per_item)
        item_done = sum(self.done[s] for s in self.per_item)
        if item_total and item_done < item_total:
            eta = (f"ETA per-item tasks {_duration(elapsed * (item_total - item_done) / item_done)}" if item_done
                   else "ETA per-item tasks: after the first task")
        elif any(self.done[s] < n for s, n in self.total.items()):
            running = [s for s, n in self.total.items() if self.done[s] < n and s not in self.per_item]
            eta = f"per-item tasks done; {', '.join(running)} running"
        else:
            eta = "done"
        return f"{counts} | {_duration(elapsed)} elapsed, {eta}"


class DaskProgress(Callback):
    """The local schedulers' hook: every run_task returns its record, whose `stage` is counted."""

    def __init__(self, progress: StageProgress):
        super().__init__()
        self.progress = progress

    def _posttask(self, key, result, dsk, state, worker_id):
        if isinstance(result, dict) and "stage" in result:
            self.progress.task_done(result["stage"])

    def _finish(self, dsk, state, errored):
        if not errored:
            self.progress.emit()
