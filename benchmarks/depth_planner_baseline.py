"""A planner on the depth image as a baseline predictor: how much of the snap label does a hand-written
geometric reading of the same depth image decide, and where does the trained network beat it?

    python benchmarks/depth_planner_baseline.py <run dir> [--thickness 0.03 0.1] [--approach 0 0.1 0.2] [--voxel 0.01] [--scenes N]

For each test scene of a finished run, depth_snap's occupancy (components/planning/depth.py: the visible
surfaces plus `thickness` behind them, from the render's depth, the noisy image the network sees) and its
robot spheres check each IK-solved goal: the gripper's spheres at the goal, and every sphere at the snap
path's waypoints, except the gripper's over the last `approach` fraction of the path (where it closes in
on the object it grasps, which lies behind the visible surface); self-collision exactly. Inputs: the depth
image, the camera, the robot and the run's IK solutions, what the network has plus the IK solutions.
"reachable" where nothing touches, compared with the run's snap labels (the meshes) overall, on the
scene-dependent proposals (evaluate's reference) and per label reason, beside the run's model at p = 0.5
and at its tuned threshold; then the path part alone (proposals whose gripper the meshes find free at the
goal: reachable or path collision). Writes nothing."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

REASONS = {0: "reachable", 1: "no IK", 2: "gripper", 3: "path"}


def scores(predicted: np.ndarray, reachable: np.ndarray, reason: np.ndarray, dependent: np.ndarray) -> str:
    right = predicted == reachable
    positive = predicted.sum()
    safety = 100.0 * (predicted & reachable).sum() / positive if positive else float("nan")
    recall = 100.0 * (predicted & reachable).sum() / max(reachable.sum(), 1)
    per_reason = " / ".join(f"{100.0 * right[reason == r].mean():.1f}" if (reason == r).any() else "-" for r in (1, 2, 3, 0))
    return (f"{100.0 * right.mean():.1f} | {safety:.1f} | {recall:.1f} | {100.0 * right[dependent].mean():.1f} | "
            f"{per_reason}")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("run_dir")
    parser.add_argument("--thickness", type=float, nargs="+", default=[0.03, 0.1],
                        help="metres of occupied space behind each visible surface (planner.thickness)")
    parser.add_argument("--voxel", type=float, default=0.01, help="occupancy voxel edge, metres (planner.voxel)")
    parser.add_argument("--approach", type=float, nargs="+", default=[0.0, 0.1, 0.2],
                        help="fractions of the path at its end where the gripper's spheres are not tested "
                             "(they approach the object they grasp, which lies behind the visible surface)")
    parser.add_argument("--scenes", type=int, default=None, help="the first N test scenes only")
    args = parser.parse_args()
    import torch

    from benchmarks.stored_run import StoredRun
    from components.planning import DepthSnapParams
    from components.planning.depth import DepthOccupancy, DepthRobot
    from components.planning.snap import linear_waypoints, waypoint_counts
    from pipeline.stages import robot_model, scene_camera

    torch.set_num_threads(1)
    run = StoredRun(args.run_dir)
    evaluate = run.artifact("evaluate")
    p = np.asarray(evaluate["proposals/p"])
    reachable = np.asarray(evaluate["proposals/reachable"], bool)
    reason = np.asarray(evaluate["proposals/reason"])
    dependent = np.asarray(evaluate["proposals/reference"], bool) != reachable
    scene_of = np.asarray(evaluate["proposals/scene"])
    threshold = (dict(evaluate.attrs)["metrics"].get("tuned") or {}).get("threshold")

    checks = run.tasks("plan_check", role="test", limit=args.scenes)
    encodes = {t.row["scene"]: t for t in run.tasks("encode", role="test", limit=args.scenes)}
    keep = np.isin(scene_of, [t.row["scene"] for t in checks])
    # per thickness: the depth planner's gripper-at-goal hit, and per approach fraction its path hit
    goal_hit = {t: [] for t in args.thickness}
    path_hit = {(t, a): [] for t in args.thickness for a in args.approach}
    self_hit, solved = [], []
    seconds = {t: 0.0 for t in args.thickness}
    robot = None
    for task in checks:
        scene, ik = task.inputs["scene"], task.inputs["ik"]
        if not np.array_equal(np.asarray(task.artifact["reachable"], bool), reachable[scene_of == task.row["scene"]]):
            raise SystemExit(f"{run.name}: scene {task.row['scene']}: evaluate's labels are not plan_check's")
        model = robot_model(scene)
        robot = robot or DepthRobot(model)
        depth = np.asarray(encodes[task.row["scene"]].inputs["render"]["depth"])
        q_start = np.asarray(scene.attrs["robot"]["q_start"], dtype=np.float32)
        q = np.asarray(ik["q"], dtype=np.float32)
        ok = np.asarray(ik["ok"], bool) & np.isfinite(q).all(axis=1)
        solved.append(ok)
        m, rows = len(q), np.flatnonzero(ok)
        counts = waypoint_counts(q_start, q[rows], float(task.params["planner"]["max_joint_step"]))
        waypoints, path_index = linear_waypoints(q_start, q[rows], counts)
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        fraction = (np.arange(len(path_index)) - starts[path_index]) / np.maximum(counts - 1, 1)[path_index]
        first_self = robot.self_checker.first_collisions(waypoints, path_index, len(rows))
        hit_self = np.zeros(m, bool)
        hit_self[rows] = first_self >= 0
        self_hit.append(hit_self)
        gripper = robot.gripper_mask
        with torch.no_grad():
            centers = model.points_on_links(torch.as_tensor(waypoints), robot.groups)  # [W, S, 3]
        for thickness in args.thickness:
            started = time.perf_counter()
            occupancy = DepthOccupancy(depth, scene_camera(scene),
                                       DepthSnapParams(thickness=thickness, voxel=args.voxel))
            with torch.no_grad():  # depth_snap's own sphere test, the arm's and the gripper's spheres apart
                at_goal = robot.occupancy_hits(occupancy, torch.as_tensor(q[rows]), gripper_only=True).numpy()
                arm = occupancy.spheres_collide(centers[:, ~gripper], robot.radii[~gripper]).numpy()  # [W]
                hand = occupancy.spheres_collide(centers[:, gripper], robot.radii[gripper]).numpy()
            seconds[thickness] += time.perf_counter() - started
            hit = np.zeros(m, bool)
            hit[rows] = at_goal
            goal_hit[thickness].append(hit)
            for approach in args.approach:
                waypoint_hit = arm | (hand & (fraction < 1.0 - approach))
                hit = np.zeros(m, bool)
                hit[rows[np.unique(path_index[waypoint_hit])]] = True
                path_hit[(thickness, approach)].append(hit)

    reachable, reason, dependent, p = reachable[keep], reason[keep], dependent[keep], p[keep]
    solved, self_hit = np.concatenate(solved), np.concatenate(self_hit)
    network = p >= (threshold if threshold is not None else 0.5)
    print(f"{run.name}: {len(checks)} test scenes, {keep.sum()} proposals, {dependent.sum()} scene-dependent "
          f"({100.0 * dependent.mean():.1f}%); voxel {args.voxel} m")
    print("\nAll proposals (the depth planner: no IK -> unreachable; its own gripper check at the goal; the path with "
          "the gripper untested over the last `approach` of it):\n")
    print("| predictor | accuracy | safety | recall | scene-dependent | right on no IK / gripper / path / reachable |")
    print("|---|---:|---:|---:|---:|---|")
    for thickness in args.thickness:
        goal = np.concatenate(goal_hit[thickness])
        for approach in args.approach:
            path = np.concatenate(path_hit[(thickness, approach)])
            guess = solved & ~goal & ~path & ~self_hit
            print(f"| depth planner, thickness {thickness}, approach {approach} ({seconds[thickness] / len(checks):.2f} s "
                  f"a scene) | {scores(guess, reachable, reason, dependent)} |")
    print(f"| the run's model, p = 0.5 | {scores(p >= 0.5, reachable, reason, dependent)} |")
    if threshold is not None:
        print(f"| the run's model, tuned threshold {threshold:.3f} | {scores(network, reachable, reason, dependent)} |")
    # The path part alone: proposals the meshes find gripper-free at the goal (labels reachable or path)
    free = (reason == 0) | (reason == 3)
    print(f"\nThe path part alone: the {free.sum()} proposals whose gripper is free at the goal (reachable {int((reason == 0).sum())}, "
          f"path {int((reason == 3).sum())}); 'reachable' = no depth hit along the path and no self-collision:\n")
    print("| predictor | accuracy | right on path / reachable | scene-dependent among them |")
    print("|---|---:|---|---:|")
    def part(guess):
        right = guess == reachable
        return (f"{100.0 * right[free].mean():.1f} | {100.0 * right[reason == 3].mean():.1f} / "
                f"{100.0 * right[reason == 0].mean():.1f} | {100.0 * right[free & dependent].mean():.1f}")
    for thickness in args.thickness:
        for approach in args.approach:
            path = np.concatenate(path_hit[(thickness, approach)])
            print(f"| depth path check, thickness {thickness}, approach {approach} | {part(solved & ~path & ~self_hit)} |")
    print(f"| self-collision only | {part(solved & ~self_hit)} |")
    print(f"| the run's model, {'tuned threshold' if threshold is not None else 'p = 0.5'} | {part(network)} |")


if __name__ == "__main__":
    main()
