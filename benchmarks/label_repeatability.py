"""How much of a label is the IK solver's luck? The test scenes of a finished run are labelled again with
other IK seeds (everything else as stored: scene, grasps, prune, planner, collision checker), and the
labels are compared with the stored ones.

    python benchmarks/label_repeatability.py <run dir> [--scenes 100] [--seeds 2] [--split test] [--choice nearest]

Why: IK runs every goal from the robot's start configuration first, and only the goals that fail there
from `ik.restarts` extra starts, drawn from `ik.seed` alone since v3 of the ik stage (the same sequence
for every scene; v2 drew it from a seed of each scene's grasps key). Which start succeeds decides the
arm configuration (a 7-DOF arm has many for one grasp), and the configuration decides whether the
straight joint-space path from the start collides. Under v2 nothing in the depth image told the
per-scene seed, so a label that flipped with it was noise to any model of the image; under v3 the flips
measure how much the labels depend on the choice of one sequence for all scenes. With R labellings of each proposal, r its share
of "reachable" ones: no predictor of the scene can be right more often than the mean of max(r, 1 - r)
(estimated from R samples, which overstates it for small R), and the pairwise flip rate f bounds that
ceiling between 1 - f and 1 - f / 2.

`--choice nearest` asks what another rule for picking the IK solution would give: every start (q_start
and the same restarts) is run to its end (solve_ik_multi) and the successful solution nearest q_start (the
largest joint move, the snap path's length in waypoints) is kept, for the stored seed and the others; the
flips are then counted between those labellings, and their differences from the stored labels reported.

Prints the flips by stored reason, the share of proposals whose IK answer (solved or not, the solution)
depends on the seed, and the ceiling. Nothing is written to the store."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

REASONS = {0: "reachable", 1: "no IK", 2: "gripper", 3: "path"}


def ceiling_bounds(labels: np.ndarray) -> dict:
    """labels [R, n] bool, R labellings of n proposals -> the ceiling's plug-in estimate and bounds."""
    share = labels.mean(axis=0)
    pairs = [(i, j) for i in range(len(labels)) for j in range(i + 1, len(labels))]
    flip = float(np.mean([np.mean(labels[i] != labels[j]) for i, j in pairs])) if pairs else 0.0
    return {"plug_in": float(np.maximum(share, 1 - share).mean()), "pairwise_flip": flip,
            "lower": 1 - flip, "upper": 1 - flip / 2}


def nearest_solution(model, pose: np.ndarray, params) -> tuple[np.ndarray, np.ndarray]:
    """Every start run to its end; the successful solution with the smallest largest joint move from q_start."""
    from components.robot.ik import solve_ik_multi

    multi = solve_ik_multi(model, pose, params.restarts + 1, params)  # q [m, k, dof], ok [m, k]
    q_start = model.q_start.cpu().numpy()
    move = np.where(multi.ok, np.abs(np.nan_to_num(multi.q) - q_start).max(axis=2), np.inf)  # [m, k]
    pick = np.argmin(move, axis=1)
    q = multi.q[np.arange(len(pose)), pick]
    ok = multi.ok.any(axis=1)
    return np.where(ok[:, None], q, 0.0).astype(np.float32), ok


def solve(model, pose: np.ndarray, ik_params: dict, seed: int, choice: str) -> dict:
    """The ik input plan_check's stage function reads (q, ok) under another seed and the chosen rule."""
    from components.robot.ik import IKParams, solve_ik

    params = IKParams.from_dict({**ik_params, "seed": seed})
    if choice == "nearest":
        q, ok = nearest_solution(model, pose, params)
        return {"q": q, "ok": ok}
    result = solve_ik(model, pose, params)
    return {"q": result.q.astype(np.float32), "ok": result.ok.astype(bool)}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir")
    parser.add_argument("--scenes", type=int, default=100)
    parser.add_argument("--seeds", type=int, default=2, help="IK seeds besides the stored one")
    parser.add_argument("--split", default="test", help="the scenes' role: train, val or test")
    parser.add_argument("--choice", choices=("first", "nearest"), default="first",
                        help="the IK's rule (first: the ik stage's, the first successful start in order)")
    args = parser.parse_args(argv)

    from benchmarks.stored_run import StoredRun
    from pipeline.engine.keys import derive_seed
    from pipeline.engine.stage import RunContext
    from pipeline.stages import REGISTRY, ik_restart_seed, robot_model

    run = StoredRun(args.run_dir)
    store = run.store
    tasks = run.tasks("plan_check", role=args.split, limit=args.scenes)
    # The scene-dependent proposals (their label with the own object alone differs), where the run has them.
    reference = {(t.get("split"), t.get("scene")): t["key"] for t in run.manifest["tasks"] if t["stage"] == "reference"}
    plan_check = REGISTRY["plan_check"].fn
    ctx = RunContext(device="cpu", num_threads=1)
    stored_all, reasons, control, control_reasons, dependent, ik_changed, ok_changed = [], [], [], [], [], [], []
    relabelled = [[] for _ in range(args.seeds)]
    started = time.perf_counter()
    for task in tasks:
        stored, inputs = task.artifact, task.inputs
        ik, grasps = inputs["ik"], inputs["grasps"]
        ik_params = ik.attrs["params"]["ik"]
        model = robot_model(inputs["scene"])
        pose = np.asarray(grasps["pose"])
        stored_all.append(np.asarray(stored["reachable"], bool))
        reasons.append(np.asarray(stored["reason"], np.uint8))
        ref_key = reference.get((task.row.get("split"), task.row.get("scene")))
        dependent.append(None if ref_key is None else
                         np.asarray(store.open("reference", ref_key)["reachable"], bool) != stored_all[-1])
        # The control first: the stored seed (as the ik stage derives it) must give the stored labels.
        answer = solve(model, pose, ik_params, ik_restart_seed(ik_params), args.choice)
        out = plan_check(task.params, {**inputs, "ik": answer}, ctx)
        control.append(np.asarray(out.arrays["reachable"], bool))
        if args.choice == "nearest":  # the rule's own answer and labels are the reference of the flips
            q0, ok0 = answer["q"], answer["ok"]
            control_reasons.append(np.asarray(out.arrays["reason"], np.uint8))
        else:
            q0, ok0 = np.asarray(ik["q"]), np.asarray(ik["ok"], bool)
        changed, ok_diff = np.zeros(len(pose), bool), np.zeros(len(pose), bool)
        for r in range(args.seeds):
            answer = solve(model, pose, ik_params, derive_seed("ik", "repeat", r) % (2**31), args.choice)
            q, ok = answer["q"], answer["ok"]
            changed |= (ok != ok0) | (ok & ok0 & (np.abs(q - q0).max(axis=1) > 1e-3))
            ok_diff |= ok != ok0
            out = plan_check(task.params, {**inputs, "ik": answer}, ctx)
            relabelled[r].append(np.asarray(out.arrays["reachable"], bool))
        ik_changed.append(changed)
        ok_changed.append(ok_diff)
    seconds = time.perf_counter() - started

    stored_labels = np.concatenate(stored_all)
    reason = np.concatenate(reasons)
    own = np.concatenate(control)  # the stored seed under --choice (the stored labels under "first")
    labels = np.stack([own] + [np.concatenate(r) for r in relabelled])  # [R, n]
    flipped = (labels != labels[:1]).any(axis=0)
    n = len(stored_labels)
    print(f"{args.run_dir}: {len(tasks)} {args.split} scenes, {n} proposals, {args.seeds} more IK seeds "
          f"({seconds:.0f} s)")
    if args.choice == "first":
        print(f"- control, the stored IK seed again: {int((own != stored_labels).sum())} labels differ "
              "from the stored ones (0 expected)")
    else:
        mix = np.concatenate(control_reasons)
        print(f"- nearest solution, the stored seed: {int((own != stored_labels).sum())} labels "
              f"({np.mean(own != stored_labels):.1%}) differ from the stored ones; reachable {own.mean():.1%} "
              f"(stored {stored_labels.mean():.1%}); reasons now " +
              ", ".join(f"{name} {np.mean(mix == code):.1%}" for code, name in REASONS.items()) + "; stored " +
              ", ".join(f"{name} {np.mean(reason == code):.1%}" for code, name in REASONS.items()))
    print(f"- IK answer depends on the seed (solved or not, or another solution): "
          f"{np.concatenate(ik_changed).mean():.1%}; solved or not: {np.concatenate(ok_changed).mean():.1%}")
    print(f"- label differs from the stored seed's under some other seed: {flipped.sum()} ({flipped.mean():.1%})")
    print("| stored reason | proposals | flipped under some other seed | share |")
    print("|---|---:|---:|---:|")
    for code, name in REASONS.items():
        rows = reason == code
        print(f"| {name} | {rows.sum()} | {flipped[rows].sum()} | {flipped[rows].mean() if rows.any() else 0:.1%} |")
    subsets = {"all": np.ones(n, bool)}
    if all(d is not None for d in dependent):
        sd = np.concatenate(dependent)
        subsets.update({"scene-dependent": sd, "the rest": ~sd})
    for name, rows in subsets.items():
        bounds = ceiling_bounds(labels[:, rows])
        print(f"- {name} ({rows.sum()} proposals): ceiling of any image model's accuracy plug-in {bounds['plug_in']:.1%} "
              f"(R = {len(labels)}); pairwise flip rate {bounds['pairwise_flip']:.2%}, so between "
              f"{bounds['lower']:.1%} and {bounds['upper']:.1%}")


if __name__ == "__main__":
    main()
