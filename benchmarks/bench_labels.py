"""Labelling throughput on the standard scene: 3 objects, about 4000 proposals (the seed's 3963).

    python benchmarks/bench_labels.py [--width 640 --height 480 --seed 3 --threads 2]

Times ik, prune and plan_check (exact FCL collision) and prints grasps/s beside the seed's 20.9 grasps/s
(189.4 s for 3963 grasps with OpenRAVE)."""
from __future__ import annotations

import argparse
import json
import platform
import resource
import time
from pathlib import Path

import numpy as np
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

ROOT = Path(__file__).resolve().parents[1]
SEED_GRASPS_PER_S = 3963 / 189.4


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--seed", type=int, default=3, help="scene index in the train split")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--target", type=int, default=4000, help="cap proposals near the seed's count")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    from components.corpus import Corpus
    from components.grasps import GraspParams, propose_grasps
    from components.planning import SnapParams, prune_gripper, snap_plan_check
    from components.robot.ik import IKParams, solve_ik
    from components.robot.model import RobotModel, RobotSpec
    from components.collision import RobotCollisionChecker
    from components.world import sample_scene, scene_seed
    from pipeline.stages import camera_from_config

    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose(config_name="config", overrides=[f"camera.width={args.width}", f"camera.height={args.height}",
                                                       "store.root=/tmp/unused"])
    cfg = OmegaConf.to_container(cfg, resolve=True)
    corpus = Corpus.from_config(cfg["corpus"])
    geometry = sample_scene(cfg["environment"], corpus, 3, "train", scene_seed(cfg["seed"], "train", args.seed))
    camera = camera_from_config(cfg["camera"])
    t0 = time.perf_counter()
    proposals = propose_grasps(geometry, camera, GraspParams.from_dict({**cfg["grasps"], "max_proposals": args.target}), seed=0)
    t_grasps = time.perf_counter() - t0
    m = len(proposals.uv)

    model = RobotModel(RobotSpec.from_config(cfg["robot"]))
    checker = RobotCollisionChecker(model, [geometry.obstacle_mesh()] + geometry.object_meshes_world())
    times = {}
    t0 = time.perf_counter()
    ik = solve_ik(model, proposals.pose, IKParams.from_dict({**cfg["ik"], "seed": 0}))
    times["ik"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    pruned = prune_gripper(checker, proposals.pose)
    times["prune"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    labels = snap_plan_check(checker, np.asarray(cfg["robot"]["q_start"], np.float32), ik.q, ik.ok, pruned,
                             SnapParams.from_dict({"max_joint_step": cfg["planner"]["max_joint_step"]}))
    times["plan_check"] = time.perf_counter() - t0
    total = sum(times.values())
    reasons = {str(r): int((labels.reason == r).sum()) for r in range(4)}
    result = {"machine": f"{platform.processor() or platform.machine()}, {torch.get_num_threads()} torch threads",
              "image": f"{args.width}x{args.height}", "proposals": m, "grasps_seconds": t_grasps,
              "seconds": times, "label_seconds": total, "grasps_per_s": m / total,
              "seed_grasps_per_s": SEED_GRASPS_PER_S, "speedup_vs_seed": (m / total) / SEED_GRASPS_PER_S,
              "reasons": reasons, "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}
    print(f"standard scene: {m} proposals at {args.width}x{args.height} (grasp sampling {t_grasps:.2f} s)")
    for stage, s in times.items():
        print(f"  {stage:<10} {s:8.2f} s  {m / s:10.1f} grasps/s")
    print(f"  {'total':<10} {total:8.2f} s  {m / total:10.1f} grasps/s   (seed: {SEED_GRASPS_PER_S:.1f} grasps/s, "
          f"x{result['speedup_vs_seed']:.1f})")
    print(f"  reasons {reasons}, peak RSS {result['peak_rss_mb']:.0f} MB")
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
