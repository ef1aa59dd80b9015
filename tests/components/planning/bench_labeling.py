"""Timings of the labelling blocks on CPU (not collected by pytest).

    PYTHONPATH=. python tests/components/planning/bench_labeling.py [n_goals]
"""
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).parent))
from scene import tabletop_scene, top_down_grasps  # noqa: E402

from components.collision.checker import RobotCollisionChecker
from components.planning import prune_gripper, snap_plan_check
from components.robot.ik import IKParams, solve_ik
from components.robot.model import RobotModel, RobotSpec
from components.robot.presets import panda_config


def main(n: int = 4000) -> None:
    print(f"torch threads {torch.get_num_threads()}")
    model = RobotModel(RobotSpec.from_config(panda_config()))
    targets = model.tcp_pose(model.random_configurations(n, seed=1))
    solve_ik(model, targets[:256])  # warm-up
    for label in ("run 1", "run 2"):
        ik = solve_ik(model, targets, IKParams())
        print(f"IK, {n} FK-generated goals ({label}): {ik.seconds:.2f} s, success {ik.success_rate:.4f}")

    t = time.perf_counter()
    checker = RobotCollisionChecker(model, tabletop_scene())
    print(f"checker init (incl. self-collision pairs, {checker.self_pairs.n_samples} samples): {time.perf_counter() - t:.2f} s, "
          f"{len(checker.self_pairs.checked)} pairs checked")
    poses = top_down_grasps(n, seed=0)
    ik = solve_ik(model, poses, IKParams())
    print(f"IK, {n} tabletop grasps: {ik.seconds:.2f} s, success {ik.success_rate:.4f}")
    t = time.perf_counter()
    pruned = prune_gripper(checker, poses)
    dt = time.perf_counter() - t
    print(f"prune: {dt:.3f} s = {n / dt:.0f} grasps/s, pruned {pruned.mean():.3f}")
    result = snap_plan_check(checker, model.q_start.numpy(), ik.q, ik.ok, pruned)
    s = checker.stats
    print(f"plan_check: {result.seconds:.3f} s = {result.grasps_per_second:.0f} grasps/s over all {n}; "
          f"{result.n_path_checked} paths checked = {result.n_path_checked / result.seconds:.0f} paths/s, "
          f"{1e3 * result.seconds / max(result.n_path_checked, 1):.3f} ms per path")
    print(f"  waypoints {int(result.n_waypoints.sum())} (mean {result.n_waypoints[result.n_waypoints > 0].mean():.1f}), "
          f"fk {s.fk_seconds:.3f} s, broad phase {s.broad_seconds:.3f} s, narrow {s.narrow_seconds:.3f} s, "
          f"{s.broad_phase_candidates} candidates, {s.fcl_calls} fcl calls")
    print(f"  reasons 0/1/2/3: {np.bincount(result.reason, minlength=4).tolist()}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 4000)
