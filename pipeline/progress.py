"""Progress of a run as log lines (logger "pipeline.progress"): Hydra sends them to the terminal and to
the job's log file. One line at most every `interval_s`: per-stage counts done/total, and an ETA for the
per-scene tasks from their rate so far; aggregates (train, evaluate) are counted as they finish, and
training logs one line per epoch itself (components.learn.module).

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

    def __init__(self, stages: list[str], per_scene: set[str], interval_s: float | None = None,
                 clock=time.monotonic):
        self.total: OrderedDict[str, int] = OrderedDict()
        for stage in stages:
            self.total[stage] = self.total.get(stage, 0) + 1
        self.done = {stage: 0 for stage in self.total}
        self.per_scene = set(per_scene) & set(self.total)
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
        scene_total = sum(self.total[s] for s in self.per_scene)
        scene_done = sum(self.done[s] for s in self.per_scene)
        if scene_total and scene_done < scene_total:
            eta = (f"ETA labels {_duration(elapsed * (scene_total - scene_done) / scene_done)}" if scene_done
                   else "ETA labels: after the first task")
        elif any(self.done[s] < n for s, n in self.total.items()):
            running = [s for s, n in self.total.items() if self.done[s] < n and s not in self.per_scene]
            eta = f"labels done; {', '.join(running)} running"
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
