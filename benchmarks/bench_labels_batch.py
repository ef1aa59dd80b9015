"""Labelling throughput over a batch of many scenes, and peak memory of one 100,000-grasp batch.

    python benchmarks/bench_labels_batch.py [--scenes 10 --width 640 --height 480 --collision fast
        --device cpu --threads 2 --big 100000 --json out.json]

Part 1: --scenes train scenes of the default config, every proposal; per scene the checker is built
(setup: self-collision pairs are cached per process, the sphere fit on disk, the distance field is per
scene), then ik, prune and plan_check (snap). Prints per-stage totals and grasps/s with and without
setup. Part 2 (--big N > 0): the standard scene's proposals tiled to N grasps (small position jitter),
labelled in one call per stage (IK and the collision checks chunk internally), and the process's peak
RSS (and peak CUDA memory on a GPU). Runs each part once: on a shared machine, repeat it."""
from __future__ import annotations

import argparse
import json
import resource
import sys
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from benchmarks.bench_labels import SEED_GRASPS_PER_S, standard_scene  # noqa: E402


def build_checker(kind, model, meshes, cfg):
    from components.collision import RobotCollisionChecker
    from components.collision.fast import FastCollisionChecker, FastParams

    exact = RobotCollisionChecker(model, meshes)
    if kind == "exact":
        return exact
    fast_cfg = {k: v for k, v in cfg["collision"].items() if k != "name"} if cfg["collision"]["name"] == "fast" else {}
    return FastCollisionChecker(model, meshes, FastParams.from_dict(fast_cfg), exact=exact)


def label_scene(kind, model, meshes, poses, cfg, seconds):
    from components.planning import SnapParams, prune_gripper, snap_plan_check
    from components.robot.ik import IKParams, solve_ik

    t0 = time.perf_counter()
    checker = build_checker(kind, model, meshes, cfg)
    t1 = time.perf_counter()
    ik = solve_ik(model, poses, IKParams.from_dict({**cfg["ik"], "seed": 0}))
    t2 = time.perf_counter()
    pruned = prune_gripper(checker, poses)
    t3 = time.perf_counter()
    labels = snap_plan_check(checker, np.asarray(cfg["robot"]["q_start"], np.float32), ik.q, ik.ok, pruned,
                             SnapParams.from_dict({"max_joint_step": cfg["planner"]["max_joint_step"]}))
    t4 = time.perf_counter()
    for stage, dt in zip(("setup", "ik", "prune", "plan_check"), (t1 - t0, t2 - t1, t3 - t2, t4 - t3)):
        seconds[stage] = seconds.get(stage, 0.0) + dt
    return labels


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--scenes", type=int, default=10)
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--collision", choices=["fast", "exact"], default="fast")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--big", type=int, default=100000, help="grasps in the one-batch memory run (0: skip)")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    from components.robot.model import RobotModel, RobotSpec

    report = {"device": args.device, "threads": torch.get_num_threads(), "collision": args.collision,
              "seed_grasps_per_s": SEED_GRASPS_PER_S}
    seconds, total = {}, 0
    model = None
    for index in range(args.scenes):
        geometry, _, proposals, cfg = standard_scene(args.width, args.height, index, 10**9)
        if model is None:
            model = RobotModel(RobotSpec.from_config(cfg["robot"]), device=args.device)
        meshes = [geometry.obstacle_mesh()] + geometry.object_meshes_world()
        label_scene(args.collision, model, meshes, proposals.pose, cfg, seconds)
        total += len(proposals.uv)
    if args.scenes:
        work = seconds["ik"] + seconds["prune"] + seconds["plan_check"]
        print(f"{args.scenes} scenes, {total} proposals, collision={args.collision}, device={args.device}, "
              f"{torch.get_num_threads()} threads")
        for stage, s in seconds.items():
            print(f"  {stage:<10} {s:8.2f} s" + (f"  {total / s:10.1f} grasps/s" if stage != "setup" else ""))
        print(f"  ik+prune+plan_check {work:.2f} s = {total / work:.0f} grasps/s; with setup "
              f"{total / (work + seconds['setup']):.0f} grasps/s (seed: {SEED_GRASPS_PER_S:.1f} grasps/s)")
        report["batch"] = {"scenes": args.scenes, "proposals": total, "seconds": seconds,
                           "grasps_per_s": total / work, "grasps_per_s_with_setup": total / (work + seconds["setup"])}
    if args.big:
        geometry, _, proposals, cfg = standard_scene(args.width, args.height, 3, 4000)
        model = model or RobotModel(RobotSpec.from_config(cfg["robot"]), device=args.device)
        meshes = [geometry.obstacle_mesh()] + geometry.object_meshes_world()
        reps = int(np.ceil(args.big / len(proposals.pose)))
        poses = np.tile(proposals.pose, (reps, 1, 1))[: args.big].copy()
        poses[:, :3, 3] += np.random.default_rng(0).normal(0, 0.002, (len(poses), 3))
        big_seconds = {}
        rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        label_scene(args.collision, model, meshes, poses, cfg, big_seconds)
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        work = big_seconds["ik"] + big_seconds["prune"] + big_seconds["plan_check"]
        print(f"one batch of {len(poses)} grasps: {work:.1f} s = {len(poses) / work:.0f} grasps/s "
              f"({', '.join(f'{k} {v:.1f} s' for k, v in big_seconds.items())}); peak RSS {peak:.0f} MB "
              f"(before the batch {rss_before:.0f} MB)")
        report["big"] = {"grasps": len(poses), "seconds": big_seconds, "grasps_per_s": len(poses) / work,
                         "peak_rss_mb": peak}
        if args.device.startswith("cuda"):
            report["big"]["peak_cuda_mb"] = torch.cuda.max_memory_allocated() / 2**20
            print(f"peak CUDA memory {report['big']['peak_cuda_mb']:.0f} MB")
    if args.json:
        args.json.write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
