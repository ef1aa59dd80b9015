"""How much of the label does the scene decide? For N scenes of an experiment, every proposal is labelled
twice with the real components (the calls of pipeline/stages.py): in its full scene, and with only its
own object in the reference environment (SceneGeometry.reference_obstacle_mesh(): the nominal table,
no distractors; the scene's own obstacle for tabletop and box). A label that changes is scene-dependent.

    python benchmarks/scene_dependence.py +experiment=varied_tabletop --scenes 20
    python benchmarks/scene_dependence.py +experiment=tabletop_mugs --scenes 20

Extra arguments are Hydra overrides (e.g. environment.obstacles.count_range=[0,0]). `--own-scene` adds
a third labelling: the own object alone in the scene's real environment (so the change splits into
"the environment" and "the other targets"). Prints the shares and the reason mix (1 no IK, 2 gripper
in collision, 3 path in collision, 0 reachable). Scenes are the experiment's training scenes 0..N-1.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

REASONS = {0: "reachable", 1: "no IK", 2: "gripper", 3: "path"}


def make_checker(model, meshes, collision: dict):
    from components.collision import RobotCollisionChecker
    from components.collision.fast import FastCollisionChecker, FastParams

    if collision.get("name", "exact") == "fast":
        return FastCollisionChecker(model, meshes, FastParams.from_dict(collision))
    return RobotCollisionChecker(model, meshes)


def label(checker, q_start, q, ok, poses, snap):
    """(reachable, reason) as the prune and plan_check stages compute them (planner snap)."""
    from components.planning import prune_gripper, snap_plan_check

    if len(poses) == 0:
        return np.zeros(0, bool), np.zeros(0, np.uint8)
    pruned = prune_gripper(checker, poses)
    result = snap_plan_check(checker, q_start, q, ok, pruned, snap)
    return result.reachable.astype(bool), result.reason.astype(np.uint8)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", type=int, default=20)
    parser.add_argument("--split", default="train", choices=("train", "test"))
    parser.add_argument("--own-scene", action="store_true", help="also label each proposal with its own object "
                                                                   "alone in the scene's real environment")
    args, overrides = parser.parse_known_args(argv)

    from components.corpus import Corpus
    from components.grasps import GraspParams, propose_grasps
    from components.planning import SnapParams
    from components.robot.ik import IKParams, solve_ik
    from components.robot.model import RobotModel, RobotSpec
    from components.world import sample_scene, scene_seed
    from pipeline.engine.keys import derive_seed
    from pipeline.stages import camera_from_config, ik_restart_seed
    from tests.conftest import compose_config

    cfg = compose_config(overrides)
    planner = dict(cfg["planner"])
    if planner.pop("name") != "snap":
        raise SystemExit("planner must be snap here")
    snap = SnapParams.from_dict(planner)
    corpus = Corpus.from_config(cfg["corpus"])
    camera = camera_from_config(cfg["camera"])
    model = RobotModel(RobotSpec.from_config(cfg["robot"]))
    q_start = np.asarray(cfg["robot"]["q_start"], dtype=np.float32)
    grasp_params = GraspParams.from_dict(cfg["grasps"])
    full_reason, ref_reason, own_reason, n_per_scene = [], [], [], []
    started = time.perf_counter()
    for index in range(args.scenes):
        seed = scene_seed(cfg["seed"], args.split, index)
        geometry = sample_scene(cfg["environment"], corpus, cfg["scene"]["n_objects"], args.split, seed)
        proposals = propose_grasps(geometry, camera, grasp_params, seed=derive_seed("grasps", "scene_dependence", seed))
        poses = proposals.pose
        ik = solve_ik(model, poses, IKParams.from_dict({**cfg["ik"], "seed": ik_restart_seed(cfg["ik"])}))
        objects = geometry.object_meshes_world()
        full = make_checker(model, geometry.obstacle_parts() + objects, cfg["collision"])
        _, reason = label(full, q_start, ik.q, ik.ok, poses, snap)
        reference = np.zeros_like(reason)
        own = np.zeros_like(reason)
        for i, mesh in enumerate(objects):
            rows = np.flatnonzero(proposals.object_index == i)
            if len(rows) == 0:
                continue
            alone = make_checker(model, geometry.reference_obstacle_parts() + [mesh], cfg["collision"])
            reference[rows] = label(alone, q_start, ik.q[rows], ik.ok[rows], poses[rows], snap)[1]
            if args.own_scene:
                alone = make_checker(model, geometry.obstacle_parts() + [mesh], cfg["collision"])
                own[rows] = label(alone, q_start, ik.q[rows], ik.ok[rows], poses[rows], snap)[1]
        full_reason.append(reason)
        ref_reason.append(reference)
        own_reason.append(own)
        n_per_scene.append(len(reason))
        changed = (reason == 0) != (reference == 0)
        print(f"scene {index}: {len(reason)} proposals, reachable {np.mean(reason == 0):.1%}, "
              f"changed {changed.mean() if len(reason) else 0:.1%}", flush=True)
    full_reason, ref_reason, own_reason = (np.concatenate(r) for r in (full_reason, ref_reason, own_reason))
    n = len(full_reason)
    changed = (full_reason == 0) != (ref_reason == 0)
    overrides_text = " ".join(overrides)
    print(f"\n{overrides_text}: {args.scenes} scenes ({args.split}), {n} proposals "
          f"({np.mean(n_per_scene):.0f} per scene), {time.perf_counter() - started:.0f} s")
    print(f"reachable: full scene {np.mean(full_reason == 0):.1%}, own object alone in the reference "
          f"environment {np.mean(ref_reason == 0):.1%}")
    print(f"scene-dependent (label changes): {changed.mean():.1%} ({changed.sum()} of {n}); "
          f"reachable -> unreachable {np.mean((ref_reason == 0) & (full_reason != 0)):.1%}, "
          f"unreachable -> reachable {np.mean((ref_reason != 0) & (full_reason == 0)):.1%}")
    if args.own_scene:
        by_env = (own_reason == 0) != (ref_reason == 0)
        by_others = (full_reason == 0) != (own_reason == 0)
        print(f"  own object alone in the real environment vs reference: {by_env.mean():.1%} change "
              f"(the environment); full vs that: {by_others.mean():.1%} (the other targets)")
    print("reason mix      " + "  ".join(f"{REASONS[r]:>9}" for r in range(4)))
    for name, reasons in (("full scene", full_reason), ("reference", ref_reason)):
        print(f"{name:<15} " + "  ".join(f"{np.mean(reasons == r):>9.1%}" for r in range(4)))
    print("changed labels, reference reason -> full reason (share of all proposals):")
    for a in range(4):
        for b in range(4):
            share = np.mean(changed & (ref_reason == a) & (full_reason == b))
            if share > 0:
                print(f"  {REASONS[a]:>9} -> {REASONS[b]:<9} {share:.1%}")


if __name__ == "__main__":
    main()
