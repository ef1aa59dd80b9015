"""Labelling throughput on the standard scene: 3 objects, about 4000 proposals (the seed's 3963).

    python benchmarks/bench_labels.py [--collision fast|exact|both] [--device cpu|cuda] [--threads 2]
        [--width 640 --height 480 --seed 3 --repeat 2 --json out.json]

Times ik, prune and plan_check (snap planner) per stage and end to end, and prints grasps/s beside the
seed's 20.9 grasps/s (189.4 s for 3963 grasps with OpenRAVE). The checker's construction (self-collision
pairs, sphere fit, distance field) is timed separately as `setup` and also reported with it included.
With --collision both (the default) the exact (FCL) and fast labels are computed and compared: the
script prints whether prune, reason, reachable and first_collision are identical and exits 1 if not.
Each stage runs --repeat times; the best time is reported (the machine may be shared)."""
from __future__ import annotations

import argparse
import json
import platform
import resource
import sys
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
SEED_GRASPS_PER_S = 3963 / 189.4


def standard_scene(width: int, height: int, seed: int, target: int):
    """(geometry, camera, proposals, cfg) of the standard scene: train scene `seed` of the default config."""
    from pipeline.schema import compose_config

    from components.corpus import Corpus
    from components.grasps import GraspParams, propose_grasps
    from components.world import sample_scene, scene_seed
    from pipeline.stages import camera_from_config

    cfg = compose_config([f"camera.width={width}", f"camera.height={height}",
                          "store.root=/tmp/unused"])
    corpus = Corpus.from_config(cfg["corpus"])
    geometry = sample_scene(cfg["environment"], corpus, 3, "train", scene_seed(cfg["seed"], "train", seed))
    camera = camera_from_config(cfg["camera"])
    proposals = propose_grasps(geometry, camera, GraspParams.from_dict({**cfg["grasps"], "max_proposals": target}), seed=0)
    return geometry, camera, proposals, cfg


def best_of(repeat: int, fn):
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def label(kind: str, model, meshes, poses, cfg, repeat: int) -> dict:
    from components.collision import RobotCollisionChecker
    from components.collision.fast import FastCollisionChecker, FastParams
    from components.planning import SnapParams, prune_gripper, snap_plan_check
    from components.robot.ik import IKParams, solve_ik

    t0 = time.perf_counter()
    checker = RobotCollisionChecker(model, meshes)
    if kind == "fast":
        fast_cfg = {k: v for k, v in cfg["collision"].items() if k != "name"} if cfg["collision"]["name"] == "fast" else {}
        checker = FastCollisionChecker(model, meshes, FastParams.from_dict(fast_cfg), exact=checker)
    setup = time.perf_counter() - t0
    seconds = {}
    seconds["ik"], ik = best_of(repeat, lambda: solve_ik(model, poses, IKParams.from_dict({**cfg["ik"], "seed": 0})))
    seconds["prune"], pruned = best_of(repeat, lambda: prune_gripper(checker, poses))
    q_start = np.asarray(cfg["robot"]["q_start"], np.float32)
    step = SnapParams.from_dict({"max_joint_step": cfg["planner"]["max_joint_step"]})
    seconds["plan_check"], labels = best_of(repeat, lambda: snap_plan_check(checker, q_start, ik.q, ik.ok, pruned, step))
    return {"setup": setup, "seconds": seconds, "ik": ik, "pruned": pruned, "labels": labels, "stats": checker.stats}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--seed", type=int, default=3, help="scene index in the train split")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--target", type=int, default=4000, help="cap proposals near the seed's count")
    parser.add_argument("--collision", choices=["fast", "exact", "both"], default="both")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    from components.robot.model import RobotModel, RobotSpec

    geometry, camera, proposals, cfg = standard_scene(args.width, args.height, args.seed, args.target)
    m = len(proposals.uv)
    meshes = [geometry.obstacle_mesh()] + geometry.object_meshes_world()
    model = RobotModel(RobotSpec.from_config(cfg["robot"]), device=args.device)
    from components.robot.ik import IKParams, solve_ik

    solve_ik(model, proposals.pose[:64], IKParams())  # warm-up (first-call allocations)
    kinds = ["exact", "fast"] if args.collision == "both" else [args.collision]
    results = {kind: label(kind, model, meshes, proposals.pose, cfg, args.repeat) for kind in kinds}
    device_name = torch.cuda.get_device_name() if args.device.startswith("cuda") else (platform.processor() or platform.machine())
    print(f"standard scene: {m} proposals at {args.width}x{args.height}, {device_name}, {torch.get_num_threads()} torch threads")
    report = {"machine": device_name, "threads": torch.get_num_threads(), "device": args.device, "proposals": m,
              "image": f"{args.width}x{args.height}", "seed_grasps_per_s": SEED_GRASPS_PER_S, "collision": {}}
    for kind, r in results.items():
        total = sum(r["seconds"].values())
        print(f"collision={kind}")
        for stage, s in r["seconds"].items():
            print(f"  {stage:<10} {s:8.3f} s  {m / s:10.1f} grasps/s")
        print(f"  {'total':<10} {total:8.3f} s  {m / total:10.1f} grasps/s   (seed: {SEED_GRASPS_PER_S:.1f} grasps/s, "
              f"x{m / total / SEED_GRASPS_PER_S:.0f})")
        print(f"  {'+ setup':<10} {total + r['setup']:8.3f} s  {m / (total + r['setup']):10.1f} grasps/s   (setup {r['setup']:.2f} s)")
        reasons = {str(k): int((r["labels"].reason == k).sum()) for k in range(4)}
        print(f"  reasons {reasons}; checker stats {r['stats']}")
        report["collision"][kind] = {"seconds": r["seconds"], "setup_seconds": r["setup"], "label_seconds": total,
                                     "grasps_per_s": m / total, "grasps_per_s_with_setup": m / (total + r["setup"]),
                                     "reasons": reasons}
    same = None
    if len(results) == 2:
        a, b = results["exact"], results["fast"]
        same = bool((a["pruned"] == b["pruned"]).all() and (a["labels"].reason == b["labels"].reason).all()
                    and (a["labels"].reachable == b["labels"].reachable).all()
                    and (a["labels"].first_collision == b["labels"].first_collision).all())
        print(f"fast labels identical to exact: {same}")
    report["identical_labels"] = same
    report["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    if args.device.startswith("cuda"):
        report["peak_cuda_mb"] = torch.cuda.max_memory_allocated() / 2**20
    print(f"peak RSS {report['peak_rss_mb']:.0f} MB")
    if args.json:
        args.json.write_text(json.dumps(report, indent=1))
    if same is False:
        sys.exit(1)


if __name__ == "__main__":
    main()
