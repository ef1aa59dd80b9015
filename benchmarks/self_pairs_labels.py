"""What checking the self-collision pairs never seen colliding costs, and which labels it changes.

    python benchmarks/self_pairs_labels.py <run dir> [<run dir> ...] [--scenes 25]

Until 2026-12-15 the pairs that never collided in 3,000 random in-limit configurations were skipped (MoveIt's
"never" exclusion), which proves nothing; now they are checked (components/collision/self_collision.py).
This relabels a finished run's scenes twice with the plan_check stage function, from their stored scene,
grasps and ik artifacts: once skipping those pairs (the old rule, patched in) and once checking them (the
current rule), and prints the seconds per scene and the labels that differ."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("run_dirs", nargs="+")
    parser.add_argument("--scenes", type=int, default=25)
    args = parser.parse_args()
    import torch

    import components.collision.checker as checker_module
    import components.collision.self_collision as self_collision
    from benchmarks.bench_fast_field import plan_check_jobs
    from pipeline.engine.stage import RunContext
    from pipeline.stages import STAGES

    torch.set_num_threads(1)
    current = self_collision.compute_self_collision_pairs

    def skipping_never(*a, **k):  # the old rule: pairs never seen colliding are not checked
        pairs = current(*a, **k)
        return self_collision.SelfCollisionPairs(sorted(set(pairs.checked) - set(pairs.never)), pairs.adjacent,
                                                 pairs.never, pairs.always, pairs.n_samples, pairs.seed,
                                                 pairs.seconds, pairs.counts)

    context = RunContext(device="cpu", num_threads=1, log_dir=None, work_dir=None)
    print("| run | scenes | proposals | reachable (never pairs skipped) | labels changed | s per scene skipped -> checked |")
    print("|---|---:|---:|---:|---:|---|")
    for run_dir in args.run_dirs:
        jobs = [(params, inputs) for params, inputs, _ in plan_check_jobs(run_dir, args.scenes)]
        labels, seconds = {}, {}
        for rule, fn in (("skipped", skipping_never), ("checked", current)):
            checker_module.compute_self_collision_pairs = fn
            STAGES["plan_check"].fn(*jobs[0], context)  # the checker's per-process tables: not a scene's cost
            started = time.perf_counter()
            labels[rule] = [STAGES["plan_check"].fn(*job, context).arrays["reachable"] for job in jobs]
            seconds[rule] = (time.perf_counter() - started) / len(jobs)
        checker_module.compute_self_collision_pairs = current
        old, new = np.concatenate(labels["skipped"]), np.concatenate(labels["checked"])
        print(f"| {run_dir} | {len(jobs)} | {len(old)} | {int(old.sum())} | {int((old != new).sum())} | "
              f"{seconds['skipped']:.3f} -> {seconds['checked']:.3f} |", flush=True)


if __name__ == "__main__":
    main()
