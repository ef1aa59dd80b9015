"""Where a stage's seconds go: cProfile of one stage function on a finished run's stored inputs.

    python benchmarks/profile_stage.py <run dir> <stage> [--scenes 16] [--sort cumulative|tottime] [--lines 30]

The first task is run once unprofiled (imports, robot tables, caches that a worker builds once), then
the stage function (`STAGES[stage].fn`, in process, one thread) runs on the next tasks of the run's
manifest under cProfile. Prints seconds per task and the profile. Nothing is written to the store."""
from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("run_dir")
    parser.add_argument("stage")
    parser.add_argument("--scenes", type=int, default=16)
    parser.add_argument("--sort", default="cumulative", choices=("cumulative", "tottime"))
    parser.add_argument("--lines", type=int, default=30)
    args = parser.parse_args()
    import torch

    from benchmarks.stored_run import StoredRun
    from pipeline.engine.stage import RunContext
    from pipeline.stages import STAGES

    torch.set_num_threads(1)
    context = RunContext(device="cpu", num_threads=1, log_dir=None, work_dir=None)
    jobs = [(t.params, t.inputs) for t in StoredRun(args.run_dir).tasks(args.stage, limit=args.scenes + 1)]
    STAGES[args.stage].fn(*jobs[0], context)  # warm: not part of a task's cost in a long-lived worker
    jobs = jobs[1:] or jobs
    profile = cProfile.Profile()
    started = time.perf_counter()
    profile.enable()
    for params, inputs in jobs:
        STAGES[args.stage].fn(params, inputs, context)
    profile.disable()
    print(f"{args.stage}: {(time.perf_counter() - started) / len(jobs):.4f} s per task over {len(jobs)} tasks "
          "(under cProfile)")
    pstats.Stats(profile).sort_stats(args.sort).print_stats(args.lines)


if __name__ == "__main__":
    main()
