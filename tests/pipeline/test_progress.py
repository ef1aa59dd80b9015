"""Progress lines: counts per stage, an ETA from the per-scene rate, at most one line per interval."""
import logging

from pipeline.engine.progress import StageProgress


class Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def test_lines_count_stages_and_estimate_the_labels(caplog):
    clock = Clock()
    stages = ["scene"] * 4 + ["ik"] * 4 + ["train"]
    progress = StageProgress(stages, per_item={"scene", "ik"}, interval_s=5.0, clock=clock)
    with caplog.at_level(logging.INFO, logger="pipeline.progress"):
        clock.now += 1.0
        progress.task_done("scene")  # 1 s after the start: no line yet
        assert progress.lines == 0
        clock.now += 5.0
        progress.task_done("scene")  # 6 s: 2 of 8 per-scene tasks in 6 s -> 18 s to go
        assert progress.lines == 1
        assert caplog.messages[-1] == "scene 2/4 ik 0/4 train 0/1 | 6s elapsed, ETA per-item tasks 18s"
        for _ in range(2):
            progress.task_done("scene")
        for _ in range(4):
            progress.task_done("ik")
        progress.task_done("items-done")  # not a stage: ignored
        assert progress.lines == 1  # still within the interval
        clock.now += 100.0
        progress.emit()
        assert caplog.messages[-1] == "scene 4/4 ik 4/4 train 0/1 | 1m46s elapsed, per-item tasks done; train running"
        clock.now += 5.0
        progress.task_done("train")
        assert caplog.messages[-1].endswith("1m51s elapsed, done")
