"""How much of the snap label do the path channels carry, before any training? Settings compared.

    python benchmarks/path_feature_separation.py <run dir> [--role test] [--scenes N] [--samples 8 32] [--footprint none all arm] [--clearance 0 1]

For each scene of a finished run (its render's depth, the image the network sees, its IK solutions), the
path channels (components/learn/path_channels.py) of every setting, and per proposal two hand-made scores
with no training: the smallest gap over the path's 4 parts and the largest shell share. Their AUROC
separates (with --clearance 1, the smallest 3D clearance as a third score), among the IK-solved proposals,
  - the path part: "path collision" against "reachable" (the proposals the meshes find gripper-free at the goal);
  - the gripper part: "gripper in collision" against "reachable" (the last part of the path ends at the goal);
  - "blocked by the scene": among the path part, those reachable with their own object alone (the run's
    reference stage), blocked against free: what only the rest of the scene decides.
Seconds per scene of each setting beside. Writes nothing."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def auroc(score: np.ndarray, positive: np.ndarray) -> float:
    """Area under the ROC curve of score for the positive class (ties count half); nan without both classes."""
    from scipy.stats import rankdata

    positive = np.asarray(positive, bool)
    n_pos, n_neg = int(positive.sum()), int((~positive).sum())
    if not n_pos or not n_neg:
        return float("nan")
    ranks = rankdata(score)
    return float((ranks[positive].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("run_dir")
    parser.add_argument("--role", default="test", help="the scenes' role in the run (test, val, train)")
    parser.add_argument("--scenes", type=int, default=None, help="the first N scenes of that role only")
    parser.add_argument("--samples", type=int, nargs="+", default=[8, 32])
    parser.add_argument("--footprint", nargs="+", default=["none", "all", "arm"])
    parser.add_argument("--clearance", type=int, nargs="+", default=[0],
                        help="1: score the 3D clearance channels (their smallest value) as well")
    args = parser.parse_args()
    import torch

    from benchmarks.stored_run import StoredRun
    from components.learn.path_channels import PathChannelParams, path_channels
    from components.planning.depth import DepthRobot
    from pipeline.stages import robot_model, scene_camera

    torch.set_num_threads(1)
    run = StoredRun(args.run_dir)
    settings = [PathChannelParams(samples=s, footprint=f, clearance=bool(c)) for s in args.samples for f in args.footprint
                for c in args.clearance]
    gap = {p: [] for p in settings}
    shell = {p: [] for p in settings}
    clear = {p: [] for p in settings}
    seconds = {p: 0.0 for p in settings}
    reasons, references, robot = [], [], None
    reference_tasks = {t.row["scene"]: t for t in run.tasks("reference", role=args.role, limit=args.scenes)}
    checks = run.tasks("plan_check", role=args.role, limit=args.scenes)
    encodes = {t.row["scene"]: t for t in run.tasks("encode", role=args.role, limit=args.scenes)}
    grasps = {t.row["scene"]: t for t in run.tasks("grasps", role=args.role, limit=args.scenes)}
    for task in checks:
        scene, ik = task.inputs["scene"], task.inputs["ik"]
        robot = robot or DepthRobot(robot_model(scene))
        depth = np.asarray(encodes[task.row["scene"]].artifact["x"][0])  # the depth channel the network reads
        uv = np.asarray(grasps[task.row["scene"]].artifact["uv"])
        q, ok = np.asarray(ik["q"], dtype=np.float32), np.asarray(ik["ok"], bool)
        rows, cols = uv[:, 1], uv[:, 0]
        for p in settings:
            started = time.perf_counter()
            channels = path_channels(depth, scene_camera(scene), robot, scene.attrs["robot"]["q_start"], uv, q, ok, p)
            seconds[p] += time.perf_counter() - started
            at = channels[:, rows, cols]  # [n_channels, m]
            gap[p].append(np.where(ok, at[: p.segments].min(0), np.nan))
            shell[p].append(np.where(ok, at[p.segments:2 * p.segments].max(0), np.nan))
            if p.clearance:
                clear[p].append(np.where(ok, at[2 * p.segments:].min(0), np.nan))
        reason = np.asarray(task.artifact["reason"])
        reasons.append(reason)
        ref = reference_tasks.get(task.row["scene"])
        references.append(np.asarray(ref.artifact["reachable"], bool) if ref is not None else np.zeros(len(reason), bool))
    reason = np.concatenate(reasons)
    alone = np.concatenate(references)
    path_part = (reason == 0) | (reason == 3)
    gripper_part = (reason == 0) | (reason == 2)
    scene_part = path_part & alone
    print(f"{run.name}: {len(checks)} {args.role} scenes; path part {path_part.sum()} (path {int((reason == 3).sum())}), "
          f"gripper part {gripper_part.sum()} (gripper {int((reason == 2).sum())}), reachable alone in the path part "
          f"{scene_part.sum()} (blocked by the scene {int((scene_part & (reason == 3)).sum())})\n")
    print("| setting | AUROC path vs reachable: -gap / shell | gripper vs reachable: -gap / shell | "
          "blocked by the scene: -gap / shell | ms a scene |")
    print("|---|---|---|---|---:|")
    for p in settings:
        g, s = np.concatenate(gap[p]), np.concatenate(shell[p])

        def pair(part, positive):
            return f"{auroc(-g[part], positive[part]):.3f} / {auroc(s[part], positive[part]):.3f}"

        print(f"| samples {p.samples}, footprint {p.footprint}{', clearance' if p.clearance else ''} | "
              f"{pair(path_part, reason == 3)} | {pair(gripper_part, reason == 2)} | {pair(scene_part, reason == 3)} | "
              f"{1000.0 * seconds[p] / len(checks):.1f} |")
        if p.clearance:  # the clearance channels' smallest value in the gap's place
            g = np.concatenate(clear[p])
            print(f"| the same, -clearance / shell | {pair(path_part, reason == 3)} | {pair(gripper_part, reason == 2)} | "
                  f"{pair(scene_part, reason == 3)} | |")


if __name__ == "__main__":
    main()
