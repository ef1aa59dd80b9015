"""How the Kinect model at the image's size compares with the model at a finer sensor, on a finished run's scenes.

    python benchmarks/noise_sensor_size.py <run dir> [--scenes 20] [--sensor-width 640]

Runs the render stage function (one thread, in process) on the run's stored scenes with noise=kinect at
noise.sensor_width_px 0 (the image's size) and at --sensor-width, and prints the share of the clean image's
returns that the noisy image lost, the median and 95th percentile of |noisy - clean| over the returns kept,
and the render task's seconds. Nothing is written to the store."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("run_dir")
    parser.add_argument("--scenes", type=int, default=20)
    parser.add_argument("--sensor-width", type=int, default=640)
    args = parser.parse_args()
    import torch

    from benchmarks.stored_run import StoredRun
    from pipeline.engine.stage import RunContext
    from pipeline.stages import STAGES

    torch.set_num_threads(1)
    context = RunContext(device="cpu", num_threads=1, log_dir=None, work_dir=None)
    tasks = list(StoredRun(args.run_dir).tasks("render", limit=args.scenes))
    stats = {0: [], args.sensor_width: []}
    for task in tasks:
        for width in stats:
            noise = {**(task.params["noise"] or {}), "name": "kinect", "sensor_width_px": width}
            started = time.perf_counter()
            out = STAGES["render"].fn({**task.params, "noise": noise}, task.inputs, context)
            seconds = time.perf_counter() - started
            depth, clean = out.arrays["depth"], out.arrays["depth_clean"]
            returns = clean > 0
            error = np.abs(depth - clean)[returns & (depth > 0)]
            stats[width].append(((returns & (depth == 0)).sum() / returns.sum(), np.median(error),
                                 np.percentile(error, 95), seconds))
    print(f"{len(tasks)} scenes of {args.run_dir}")
    for width, rows in stats.items():
        rows = np.array(rows)
        print(f"sensor_width_px={width}: returns lost {100 * rows[:, 0].mean():.2f}%, |error| median "
              f"{1e3 * rows[:, 1].mean():.1f} mm, p95 {1e3 * rows[:, 2].mean():.1f} mm, render {rows[:, 3].mean():.3f} s a scene")


if __name__ == "__main__":
    main()
