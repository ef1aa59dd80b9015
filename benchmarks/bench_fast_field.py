"""plan_check seconds per scene against the fast checker's distance-field settings, on a finished run's
scenes, with the labels checked equal to the run's own.

    python benchmarks/bench_fast_field.py <run dir> [--scenes 12] [--threads 1]

The distance field (components/collision/sdf.py) is only a lower bound in front of the exact FCL
distances: a coarser grid or sparser surface samples leave more to FCL, never another label. Its build
(every mesh of the scene, each non-convex one through a KD-tree of surface samples) is a per-scene cost,
so its resolution trades build time against exact distances. Each variant relabels the same scenes from
their stored scene / grasps / ik artifacts (the plan_check stage function, in process) and must give
the run's reachable labels bit for bit."""
from __future__ import annotations

import argparse
import copy
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

VARIANTS = ({"sdf_spacing": 0.01, "sample_edge": 0.003}, {"sdf_spacing": 0.015, "sample_edge": 0.005},
            {"sdf_spacing": 0.02, "sample_edge": 0.006}, {"sdf_spacing": 0.03, "sample_edge": 0.006})


def plan_check_jobs(run_dir: str, n_scenes: int) -> list[tuple[dict, dict, np.ndarray]]:
    """The first n plan_check tasks of a finished run: (params, inputs, the run's reachable labels) each, the
    inputs (scene, grasps, ik) opened from the run's store, ready for `STAGES["plan_check"].fn`."""
    import pipeline.stages  # noqa: F401  (registers the stages)
    from benchmarks.stored_run import StoredRun

    return [(t.params, t.inputs, np.asarray(t.artifact["reachable"]))
            for t in StoredRun(run_dir).tasks("plan_check", limit=n_scenes)]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("run_dir")
    parser.add_argument("--scenes", type=int, default=12)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    import torch

    from pipeline.engine.stage import RunContext
    from pipeline.stages import STAGES

    torch.set_num_threads(args.threads)
    jobs = plan_check_jobs(args.run_dir, args.scenes)
    context = RunContext(device="cpu", num_threads=args.threads, log_dir=None, work_dir=None)
    STAGES["plan_check"].fn(jobs[0][0], jobs[0][1], context)  # imports, robot tables: not part of a scene's cost
    print(f"{args.run_dir}: {len(jobs)} scenes, {sum(len(j[2]) for j in jobs)} proposals, {args.threads} thread(s)")
    print("| sdf_spacing | sample_edge | plan_check s per scene | labels equal the run's |\n|---:|---:|---:|---|")
    for variant in VARIANTS:
        started, same = time.perf_counter(), True
        for params, inputs, reachable in jobs:
            params = copy.deepcopy(params)
            params["collision"].update(variant)
            output = STAGES["plan_check"].fn(params, inputs, context)
            same &= bool(np.array_equal(output.arrays["reachable"], reachable))
        seconds = (time.perf_counter() - started) / len(jobs)
        print(f"| {variant['sdf_spacing']} | {variant['sample_edge']} | {seconds:.3f} | {'yes' if same else 'NO'} |",
              flush=True)


if __name__ == "__main__":
    main()
