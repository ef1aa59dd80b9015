"""Where a trained model's test errors lie: by how IK solved the proposal (from the start configuration,
from a restart, not at all) and by whether its gripper label is fragile (flips when the grasp moves by
less than a pixel). Reads a finished run's evaluate artifact and its stored inputs; writes nothing.

    python benchmarks/error_anatomy.py <run dir> [--delta 0.004] [--compare <run dir> ...]

--compare: further runs on the same test scenes and labels (baselines, replicates, other models), scored on
the first run's split into fragile and robust labels: accuracy at p = 0.5 and at each run's tuned threshold,
on all test proposals, on the robust ones (no label within 4 mm of flipping) and on the fragile ones.

Why: a label the network cannot learn from the image is either arbitrary (which IK start succeeded
decides the arm's configuration, and with it the straight path) or finer than the image (a clearance of
a few millimetres at ~8 mm a pixel). Errors concentrated on restart-solved or fragile proposals would
point at the labels; errors on start-solved, robust proposals point at the model. Predictions are taken
at the run's validation-tuned threshold (p = 0.5 where it has none)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

REASONS = {0: "reachable", 2: "gripper", 3: "path"}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("run_dir")
    parser.add_argument("--delta", type=float, default=0.004, help="metres the grasp moves along each hand axis")
    parser.add_argument("--compare", nargs="*", default=[], help="other runs on the same test scenes")
    args = parser.parse_args()
    import torch

    from benchmarks.stored_run import StoredRun
    from components.robot.ik import IKParams, solve_ik
    from pipeline.stages import collision_checker, robot_model

    torch.set_num_threads(1)
    run = StoredRun(args.run_dir)
    group = run.artifact("evaluate")
    threshold = (dict(group.attrs)["metrics"].get("tuned") or {}).get("threshold", 0.5)
    p = np.asarray(group["proposals/p"])
    reachable = np.asarray(group["proposals/reachable"], bool)
    reason = np.asarray(group["proposals/reason"])
    right = (p >= threshold) == reachable

    from_start, fragile = [], []
    for ik_task, prune_task in zip(run.tasks("ik", role="test"), run.tasks("prune", role="test")):
        pose = np.asarray(ik_task.inputs["grasps"]["pose"])
        start_only = IKParams.from_dict({**ik_task.params["ik"], "restarts": 0})
        from_start.append(solve_ik(robot_model(ik_task.inputs["scene"]), pose, start_only).ok)
        checker = collision_checker(prune_task.inputs["scene"], "cpu", {"name": "exact"})
        stored = np.asarray(prune_task.artifact["gripper_in_collision"], bool)
        flips = np.zeros(len(pose), bool)
        for axis in range(3):
            for sign in (-1.0, 1.0):
                moved = pose.copy()
                moved[:, :3, 3] += sign * args.delta * pose[:, :3, axis]
                flips |= np.asarray(checker.gripper_in_collision(moved), bool) != stored
        fragile.append(flips)
    start, fragile = np.concatenate(from_start), np.concatenate(fragile)
    if len(start) != len(p):
        raise SystemExit(f"{args.run_dir}: {len(start)} test proposals in ik, {len(p)} in evaluate")
    solved = reason != 1
    print(f"{args.run_dir}: {len(p)} test proposals, threshold {threshold:.3f}, accuracy {100 * right.mean():.1f}")
    print("| IK solved | proposals | accuracy | share reachable / gripper / path | accuracy on reachable / path |")
    print("|---|---:|---:|---|---|")
    for name, rows in (("from the start configuration", solved & start), ("from a restart", solved & ~start),
                       ("not (no IK)", ~solved)):
        shares = " / ".join(f"{100 * (reason[rows] == r).mean():.0f}%" for r in REASONS) if rows.any() else "-"
        per = " / ".join(f"{100 * right[rows & (reason == r)].mean():.1f}" if (rows & (reason == r)).any() else "-"
                         for r in (0, 3))
        print(f"| {name} | {rows.sum()} ({100 * rows.mean():.1f}%) | {100 * right[rows].mean():.1f} | {shares} | {per} |")
    print(f"\n| label | proposals | fragile at {1000 * args.delta:.0f} mm | accuracy on fragile / robust |")
    print("|---|---:|---:|---|")
    for r, name in REASONS.items():
        rows = reason == r
        f = rows & fragile
        print(f"| {name} | {rows.sum()} | {100 * f.sum() / max(rows.sum(), 1):.1f}% | "
              f"{100 * right[f].mean():.1f} / {100 * right[rows & ~fragile].mean():.1f} |")
    wrong = ~right & solved
    print(f"\nerrors on solved proposals: {wrong.sum()}; on fragile ones {(wrong & fragile).sum()}, "
          f"on restart-solved ones {(wrong & ~start).sum()}")
    if args.compare:
        compare_runs([args.run_dir, *args.compare], reachable, reason, fragile)


def compare_runs(run_dirs: list[str], reachable: np.ndarray, reason: np.ndarray, fragile: np.ndarray) -> None:
    """Each run's accuracy (%) at p = 0.5 and at its tuned threshold, on all, robust and fragile test labels."""
    from benchmarks.stored_run import StoredRun

    print(f"\n| run | accuracy p = 0.5: all / robust / fragile | tuned: all / robust / fragile | errors on robust "
          f"labels (of {int((~fragile).sum())}) |")
    print("|---|---|---|---:|")
    for run_dir in run_dirs:
        group = StoredRun(run_dir).artifact("evaluate")
        p = np.asarray(group["proposals/p"])
        if len(p) != len(reachable) or not np.array_equal(np.asarray(group["proposals/reachable"], bool), reachable) \
                or not np.array_equal(np.asarray(group["proposals/reason"]), reason):
            raise SystemExit(f"{run_dir}: its test proposals or labels differ from the first run's")
        tuned = (dict(group.attrs)["metrics"].get("tuned") or {}).get("threshold", 0.5)
        cells, robust_errors = [], 0
        for threshold in (0.5, tuned):
            right = (p >= threshold) == reachable
            cells.append(" / ".join(f"{100 * right[rows].mean():.1f}" for rows in (slice(None), ~fragile, fragile)))
            robust_errors = int((~right & ~fragile).sum())  # at the tuned threshold (the last)
        print(f"| {run_dir} | {cells[0]} | {cells[1]} | {robust_errors} |")


if __name__ == "__main__":
    main()
