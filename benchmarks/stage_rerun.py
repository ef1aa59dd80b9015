"""Does a change to a stage's code keep its bytes, and what does it cost? The stage function runs again on a
finished run's stored inputs, and every array it returns is compared with the stored artifact's.

    python benchmarks/stage_rerun.py <run dir> <stage> [--scenes 50] [--role test]

For a change that must not move a label or an input channel (a faster path stage, a cheaper bound in
plan_check's proof) without a new stage version: run it on runs made before the change. Prints seconds per
task, wall and CPU (in process, one thread, the first task unmeasured: a long-lived worker's caches; on a shared
machine the CPU seconds vary less) and the tasks whose
arrays differ, with the array and how many of its values. Exits 1 when any task differs. Nothing is
written to the store."""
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
    parser.add_argument("stage")
    parser.add_argument("--scenes", type=int, default=50)
    parser.add_argument("--role", default=None, help="train, val or test (default: every task in manifest order)")
    args = parser.parse_args()
    import torch

    from benchmarks.stored_run import StoredRun
    from pipeline.engine.stage import RunContext
    from pipeline.stages import STAGES

    torch.set_num_threads(1)
    context = RunContext(device="cpu", num_threads=1, log_dir=None, work_dir=None)
    run = StoredRun(args.run_dir)
    rows = run.rows(args.stage, args.role, args.scenes + 1)
    fn = STAGES[args.stage].fn
    first = run.open(rows[0])
    fn(first.params, first.inputs, context)  # warm: not part of a task's cost in a long-lived worker
    seconds, cpu, differing, measured = 0.0, 0.0, [], rows[1:] or rows
    for row in measured:
        task = run.open(row)
        started, started_cpu = time.perf_counter(), time.process_time()
        out = fn(task.params, task.inputs, context)
        seconds += time.perf_counter() - started
        cpu += time.process_time() - started_cpu
        for name, value in out.arrays.items():
            value, stored = np.asarray(value), np.asarray(task.artifact[name])
            if value.shape != stored.shape or value.dtype != stored.dtype:
                differing.append((row.get("scene"), name, f"{value.dtype}{list(value.shape)} vs {stored.dtype}{list(stored.shape)}"))
            elif not np.array_equal(value, stored, equal_nan=True):
                differing.append((row.get("scene"), name, f"{int((value != stored).sum())} values"))
    print(f"{args.stage}: {seconds / len(measured):.4f} s per task ({cpu / len(measured):.4f} s of CPU) over "
          f"{len(measured)} tasks of {args.run_dir}; "
          f"{len(measured) - len({d[0] for d in differing})} of {len(measured)} byte-identical to the store")
    for scene, name, what in differing[:20]:
        print(f"  scene {scene}: {name} differs ({what})")
    sys.exit(1 if differing else 0)


if __name__ == "__main__":
    main()
