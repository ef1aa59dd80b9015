"""How many snap labels the continuous-time proof changes, against the discrete check at the waypoints.

    python benchmarks/continuous_labels.py [--scenes standard box cluttered] [--seed 3] [--target 4000] [--exact]

Scenes: "standard" (tabletop, 3 objects, train scene --seed, 640x480, proposals capped at --target: the
labelling benchmark's scene), "box" (+experiment=box_mugs) and "cluttered" (+experiment=varied_tabletop:
distractors between the robot and the targets). Each scene is labelled twice with collision=fast and the
snap planner: continuous=false (waypoints only) and continuous=true (each segment proven, else a path
collision). Prints the labels that change and the proof's counts and seconds."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
EXPERIMENTS = {"standard": [], "box": ["+experiment=box_mugs"], "cluttered": ["+experiment=varied_tabletop"]}


def scene(name: str, seed: int, target: int):
    from pipeline.schema import compose_config

    from components.corpus import Corpus
    from components.grasps import GraspParams, propose_grasps
    from components.world import sample_scene, scene_seed
    from pipeline.stages import camera_from_config

    cfg = compose_config([*EXPERIMENTS[name], "camera.width=640", "camera.height=480",
                          "store.root=/tmp/unused"])
    corpus = Corpus.from_config(cfg["corpus"])
    geometry = sample_scene(cfg["environment"], corpus, cfg["scene"]["n_objects"], "train",
                            scene_seed(cfg["seed"], "train", seed))
    camera = camera_from_config(cfg["camera"])
    proposals = propose_grasps(geometry, camera, GraspParams.from_dict({**cfg["grasps"], "max_proposals": target}), seed=0)
    return geometry, proposals, cfg


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--scenes", nargs="+", default=list(EXPERIMENTS), choices=list(EXPERIMENTS))
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--target", type=int, default=4000)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--exact", action="store_true",
                        help="also label each scene with collision=exact (FCL alone, its proof without the sphere "
                             "bounds: tens of seconds a scene) and print whether its labels equal collision=fast's")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    from components.collision import RobotCollisionChecker
    from components.collision.fast import FastCollisionChecker, FastParams
    from components.planning import SnapParams, prune_gripper, snap_plan_check
    from components.robot.ik import IKParams, solve_ik
    from components.robot.model import RobotModel, RobotSpec

    print("| scene | proposals | paths checked | reachable (waypoints) | reachable (continuous) | changed | "
          "touching between waypoints | unproven | bisections | exact distances | proof seconds | check seconds |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for name in args.scenes:
        geometry, proposals, cfg = scene(name, args.seed, args.target)
        model = RobotModel(RobotSpec.from_config(cfg["robot"]))
        meshes = [geometry.obstacle_mesh()] + geometry.object_meshes_world()
        fast_cfg = {k: v for k, v in cfg["collision"].items() if k != "name"}
        checker = FastCollisionChecker(model, meshes, FastParams.from_dict(fast_cfg), exact=RobotCollisionChecker(model, meshes))
        ik = solve_ik(model, proposals.pose, IKParams.from_dict({**cfg["ik"], "seed": 0}))
        pruned = prune_gripper(checker, proposals.pose)
        q_start = np.asarray(cfg["robot"]["q_start"], np.float32)
        step = cfg["planner"]["max_joint_step"]
        t0 = time.perf_counter()
        discrete = snap_plan_check(checker, q_start, ik.q, ik.ok, pruned, SnapParams(max_joint_step=step, continuous=False))
        t1 = time.perf_counter()
        proven = snap_plan_check(checker, q_start, ik.q, ik.ok, pruned, SnapParams(max_joint_step=step, continuous=True))
        t2 = time.perf_counter()
        assert not (proven.reachable & ~discrete.reachable).any(), "the proof can only take reachable labels away"
        codes = proven.continuous
        stats = proven.continuous_stats
        print(f"| {name} | {len(proposals.uv)} | {discrete.n_path_checked} | {int(discrete.reachable.sum())} | "
              f"{int(proven.reachable.sum())} | {int((proven.reachable != discrete.reachable).sum())} | "
              f"{int((codes == 2).sum())} | {int((codes == 3).sum())} | {stats['n_bisections']} | "
              f"{stats['n_exact_distances']} | {stats['seconds']:.3f} | {t1 - t0:.3f} -> {t2 - t1:.3f} |")
        if args.exact:
            t3 = time.perf_counter()
            exact = snap_plan_check(checker.exact, q_start, ik.q, ik.ok, prune_gripper(checker.exact, proposals.pose),
                                    SnapParams(max_joint_step=step, continuous=True))
            same = all(np.array_equal(getattr(exact, k), getattr(proven, k))
                       for k in ("reachable", "reason", "first_collision", "continuous"))
            print(f"  {name}: collision=exact labels (reachable, reason, first collision, continuous code) identical "
                  f"to collision=fast's: {same} ({time.perf_counter() - t3:.1f} s)")


if __name__ == "__main__":
    main()
