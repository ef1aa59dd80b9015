"""Where a scene's label seconds go, and which of them a larger batch would share: the per-scene setup, the
solver's launches, and the per-proposal work of the continuous-time proof.

    python benchmarks/label_cost_floor.py <run dir> [--scenes 16] [--ik-batch 16] [--tile 1,4,16]

In process, one thread, on a finished run's stored inputs (its first --scenes plan_check tasks and their ik and
prune tasks). A first pass runs ik, prune and plan_check on every one of those scenes, so that every corpus
object's structures (BVH, surface samples, inside tests) and the robot's tables are built: the best case of a
long-lived worker that has seen every object. Then, per scene:

- ik: the stage function on the scene's goals; and the goals of --ik-batch scenes solved in one call (issue 11's
  scene batching, which the stages do not do: the solutions' last bits depend on the batch), per scene;
- prune: the scene's exact checker built (FCL objects posed, the environment's boxes), then the gripper test;
- plan_check: the scene's fast checker built on that exact checker (its distance field over the posed objects,
  the sphere tables), then the labels (the waypoint checks and the continuous-time proof);
- plan_check's labels again with each scene's proposals tiled --tile times (the copies' IK solutions jittered by
  0.01 rad, so that they are new paths of the same kind), with the continuous-time proof on and off, in seconds
  per original scene: what a batch k times larger would cost if it were as cheap per row as one scene's batch.

The builds depend on where the scene's objects stand, so no other scene's can be used. Prints each part's mean
seconds, the proposals a scene, and what the issue's 5,000 grasps/s allows a scene (its proposals / 5,000)."""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

GOAL_GRASPS_PER_S = 5000
JITTER_RAD = 0.01


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("run_dir")
    parser.add_argument("--scenes", type=int, default=16)
    parser.add_argument("--ik-batch", type=int, default=16)
    parser.add_argument("--tile", default="1,4,16", help="comma-separated copies of each scene's proposals")
    args = parser.parse_args()
    tiles = [int(k) for k in args.tile.split(",") if k]
    if not tiles or min(tiles) < 1:
        raise SystemExit(f"--tile {args.tile!r}: give copies >= 1, e.g. 1,4,16")
    import torch

    from benchmarks.stored_run import StoredRun
    from components.planning import SnapParams, snap_plan_check
    from components.resources import RESOURCES
    from components.robot.ik import IKParams, solve_ik
    from pipeline.engine.stage import RunContext
    from pipeline.stages import STAGES, collision_checker, ik_restart_seed, robot_model

    torch.set_num_threads(1)
    context = RunContext(device="cpu", num_threads=1, log_dir=None, work_dir=None)
    run = StoredRun(args.run_dir)
    rows_by_key = {(t["stage"], t["key"]): t for t in run.manifest["tasks"]}
    tasks = []
    for row in run.rows("plan_check")[:args.scenes]:
        plan = run.open(row)
        tasks.append((run.open(rows_by_key[("ik", plan.inputs["ik"].attrs["key"])]),
                      run.open(rows_by_key[("prune", plan.inputs["prune"].attrs["key"])]), plan))
    collision = tasks[0][2].params["collision"]
    planner = {k: v for k, v in tasks[0][2].params["planner"].items() if k not in ("name", "k")}
    if collision.get("name") != "fast" or tasks[0][2].params["planner"].get("name") != "snap":
        raise SystemExit(f"{args.run_dir}: plan_check ran with collision={collision.get('name')!r}, planner="
                         f"{tasks[0][2].params['planner'].get('name')!r}; this benchmark times the default (fast, snap)")

    for ik, prune, plan in tasks:  # every object's structures and the robot's tables built once
        STAGES["ik"].fn(ik.params, ik.inputs, context)
        STAGES["prune"].fn(prune.params, prune.inputs, context)
        STAGES["plan_check"].fn(plan.params, plan.inputs, context)

    parts: dict[str, list[float]] = {k: [] for k in ("ik", "exact_build", "prune", "fast_build", "plan_check")}
    tiled: dict[tuple[bool, int], list[float]] = {(proof, k): [] for proof in (True, False) for k in tiles}
    proposals = []
    checkers = RESOURCES.per_thread("collision-checkers", 4)
    for ik, prune, plan in tasks:
        scene = plan.inputs["scene"]
        proposals.append(int(plan.artifact["reachable"].shape[0]))
        started = time.perf_counter()
        STAGES["ik"].fn(ik.params, ik.inputs, context)
        parts["ik"].append(time.perf_counter() - started)
        checkers.clear()  # the scene's checkers built afresh, through the stages' own memo
        started = time.perf_counter()
        collision_checker(scene, context.device, {"name": "exact"})
        parts["exact_build"].append(time.perf_counter() - started)
        started = time.perf_counter()
        STAGES["prune"].fn(prune.params, prune.inputs, context)
        parts["prune"].append(time.perf_counter() - started)
        started = time.perf_counter()
        fast = collision_checker(scene, context.device, collision)
        parts["fast_build"].append(time.perf_counter() - started)
        started = time.perf_counter()
        STAGES["plan_check"].fn(plan.params, plan.inputs, context)
        parts["plan_check"].append(time.perf_counter() - started)
        if len(checkers) != 2:
            raise SystemExit("prune or plan_check built a checker of its own: the timings above would hold a build")
        q = np.asarray(plan.inputs["ik"]["q"], dtype=np.float32)
        ok = np.asarray(plan.inputs["ik"]["ok"], dtype=bool)
        pruned = np.asarray(plan.inputs["prune"]["gripper_in_collision"], dtype=bool)
        q_start = np.asarray(scene.attrs["robot"]["q_start"], dtype=np.float32)
        for k in tiles:
            rng = np.random.default_rng(0)
            q_tiled = np.concatenate([q] + [q + rng.normal(0.0, JITTER_RAD, q.shape).astype(np.float32)
                                            for _ in range(k - 1)])
            for proof in (True, False):
                snap = SnapParams.from_dict({**planner, "continuous": proof})
                started = time.perf_counter()
                snap_plan_check(fast, q_start, q_tiled, np.tile(ok, k), np.tile(pruned, k), snap)
                tiled[(proof, k)].append((time.perf_counter() - started) / k)

    batched = []
    for lo in range(0, len(tasks) - args.ik_batch + 1, args.ik_batch):
        group = tasks[lo:lo + args.ik_batch]
        params = IKParams.from_dict({**group[0][0].params["ik"], "seed": ik_restart_seed(group[0][0].params["ik"])})
        poses = np.concatenate([np.asarray(ik.inputs["grasps"]["pose"]) for ik, _, _ in group])
        model = robot_model(group[0][2].inputs["scene"], context.device)
        started = time.perf_counter()
        solve_ik(model, poses, params)
        batched.append((time.perf_counter() - started) / len(group))

    mean = {k: statistics.mean(v) for k, v in parts.items()}
    per_scene = statistics.mean(proposals)
    print(f"{args.run_dir}: {len(tasks)} scenes, {per_scene:.0f} proposals a scene (in process, one thread, every "
          "object's structures built beforehand)")
    print(f"  ik           {mean['ik']:.4f} s a scene"
          + (f"; {args.ik_batch} scenes' goals in one call: {statistics.mean(batched):.4f} s a scene" if batched else ""))
    print(f"  prune        {mean['exact_build']:.4f} s the scene's exact checker + {mean['prune']:.4f} s the test")
    print(f"  plan_check   {mean['fast_build']:.4f} s the scene's fast checker + {mean['plan_check']:.4f} s the labels")
    labels = sum(mean.values())
    print(f"  labels       {labels:.4f} s a scene = {per_scene / labels:.0f} grasps/s; of it the scene's two "
          f"checker builds {mean['exact_build'] + mean['fast_build']:.4f} s")
    for k in tiles:
        on, off = statistics.mean(tiled[(True, k)]), statistics.mean(tiled[(False, k)])
        print(f"  plan_check's labels, proposals x{k:<3d} {on:.4f} s per original scene with the continuous-time proof, "
              f"{off:.4f} without")
    print(f"  {GOAL_GRASPS_PER_S:,} grasps/s allows {per_scene / GOAL_GRASPS_PER_S:.4f} s a scene for ik + prune + "
          "plan_check")


if __name__ == "__main__":
    main()
