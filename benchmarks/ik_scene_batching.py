"""Would one IK batch across several scenes pay (issue 11, item 1)? The ik stage of a finished run, scene
by scene as the pipeline runs it, against the same scenes' goals solved in one batch.

    python benchmarks/ik_scene_batching.py <run dir> [--scenes 16] [--repeat 3]

Since v3 of the ik stage every scene's restarts are the same sequence (`ik.seed`), so one batch over
several scenes should answer each goal as its own scene's task does: solved or not and the solution,
bit for bit, are compared (the batch's float rounding may differ in the last bits, which would make an
artifact's bytes depend on its batch mates). Prints the best-of-`--repeat` seconds per scene of both ways, one
thread. Nothing is written to the store."""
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
    parser.add_argument("--scenes", type=int, default=16)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    import torch

    from benchmarks.stored_run import StoredRun
    from components.robot.ik import IKParams, solve_ik
    from pipeline.engine.stage import RunContext
    from pipeline.stages import STAGES, ik_restart_seed, robot_model

    torch.set_num_threads(1)
    context = RunContext(device="cpu", num_threads=1)
    jobs = [(t.params, t.inputs) for t in StoredRun(args.run_dir).tasks("ik", limit=args.scenes)]
    params = jobs[0][0]
    if any(p["ik"] != params["ik"] for p, _ in jobs):
        raise SystemExit(f"{args.run_dir}: its ik tasks differ in their ik settings; one batch needs one")
    model = robot_model(jobs[0][1]["scene"])
    poses = [np.asarray(inputs["grasps"]["pose"]) for _, inputs in jobs]
    ik_params = IKParams.from_dict({**params["ik"], "seed": ik_restart_seed(params["ik"])})
    STAGES["ik"].fn(*jobs[0], context)  # warm: imports and the robot's tables, built once per worker

    per_scene_best = batched_best = float("inf")
    for _ in range(args.repeat):
        started = time.perf_counter()
        alone = [STAGES["ik"].fn(p, inputs, context).arrays for p, inputs in jobs]
        per_scene_best = min(per_scene_best, time.perf_counter() - started)
        started = time.perf_counter()
        together = solve_ik(model, np.concatenate(poses), ik_params)
        batched_best = min(batched_best, time.perf_counter() - started)
    q_alone = np.concatenate([a["q"] for a in alone])
    ok_alone = np.concatenate([a["ok"] for a in alone])
    same_ok = int((ok_alone == together.ok).sum())
    both = ok_alone & together.ok
    same_q = int((q_alone[both] == together.q[both]).all(axis=1).sum())
    max_dq = float(np.abs(q_alone[both] - together.q[both]).max()) if both.any() else 0.0
    n, goals = len(jobs), len(ok_alone)
    print(f"{n} scenes, {goals} goals ({goals / n:.0f} a scene), best of {args.repeat}, one thread")
    print(f"scene by scene (the ik stage): {per_scene_best / n:.4f} s a scene")
    print(f"one batch of all {n} scenes:   {batched_best / n:.4f} s a scene ({per_scene_best / batched_best:.2f}x)")
    print(f"same answer (solved or not): {same_ok} of {goals}; same solution bit for bit: {same_q} of {int(both.sum())} "
          f"(largest joint difference {max_dq:.2e} rad)")


if __name__ == "__main__":
    main()
