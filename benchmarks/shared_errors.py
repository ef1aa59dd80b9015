"""The test errors that every one of several runs makes, against the path channels at the goal: is the floor the
models share a matter of the network or of what its inputs say?

    python benchmarks/shared_errors.py <run dir> <run dir> [...]   # runs on the same test scenes and labels

Reads the runs' evaluate artifacts (the probability image of each test scene) and the first run's stored test
inputs (grasps, plan_check, path); writes nothing. Per label reason (reachable, path collision, gripper in
collision), for the IK-solved test grasps that every run gets wrong and those every run gets right: their count
and the quantiles of the path channels' smallest clearance over the four quarters (metres: the robot's spheres,
collision=fast's conservative fit, against the visible surfaces' voxels; negative: a sphere overlaps them). A
shared error whose clearance lies where the right answers of the other label lie is one the inputs cannot decide."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

REASONS = ((0, "reachable"), (3, "path collision"), (2, "gripper in collision"))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("run_dirs", nargs="+")
    args = parser.parse_args()
    from pipeline.report import _open

    def tasks(run_dir: str) -> list[dict]:
        manifest = Path(run_dir) / "manifest.json"
        if not manifest.is_file():
            raise SystemExit(f"{run_dir}: no manifest.json (give the output directories of finished runs)")
        return json.loads(manifest.read_text())["tasks"]

    inputs: dict[int, dict[str, str]] = {}
    for t in tasks(args.run_dirs[0]):
        if t.get("role") == "test" and t["stage"] in ("grasps", "path", "plan_check"):
            inputs.setdefault(t["scene"], {})[t["stage"]] = t["path"]
    scenes = sorted(inputs)
    images = []
    for run_dir in args.run_dirs:
        evaluate = [t for t in tasks(run_dir) if t["stage"] == "evaluate"]
        if not evaluate:
            raise SystemExit(f"{run_dir}: no evaluate task in its manifest")
        images.append(np.asarray(_open(evaluate[0]["path"])["p"][...]))  # [test scenes, H, W]
        if len(images[-1]) != len(scenes):
            raise SystemExit(f"{run_dir}: {len(images[-1])} test scenes, {args.run_dirs[0]} has {len(scenes)}")
    y, reason, clearance, p = [], [], [], []
    for i, scene in enumerate(scenes):
        missing = {"grasps", "path", "plan_check"} - set(inputs[scene])
        if missing:
            raise SystemExit(f"{args.run_dirs[0]}: test scene {scene} has no {', '.join(sorted(missing))} task")
        uv = np.asarray(_open(inputs[scene]["grasps"])["uv"][...])
        labels = _open(inputs[scene]["plan_check"])
        y.append(np.asarray(labels["reachable"][...], dtype=bool))
        reason.append(np.asarray(labels["reason"][...]))
        channels = np.asarray(_open(inputs[scene]["path"])["channels"][...])  # [n, 12]: gap, shell, clearance x 4
        if channels.shape[1] < 12:
            raise SystemExit(f"{args.run_dirs[0]}: its path channels have no clearance group (model.path_clearance)")
        clearance.append(channels[:, 8:12].min(axis=1))
        p.append(np.stack([image[i][uv[:, 1], uv[:, 0]] for image in images], axis=1))
    y, reason, clearance, p = (np.concatenate(x) for x in (y, reason, clearance, p))
    clip = 0.2  # PathChannelParams.clip: the channels are clipped to +-clip and divided by it
    wrong = (p >= 0.5) != y[:, None]
    solved = reason != 1
    every_wrong, every_right = wrong.all(axis=1) & solved, (~wrong).all(axis=1) & solved
    print(f"{len(y)} test grasps, {solved.sum()} IK-solved; wrong in all {len(args.run_dirs)} runs: {every_wrong.sum()} "
          f"({100 * every_wrong.sum() / solved.sum():.2f}% of the solved), right in all: {every_right.sum()}")
    for code, name in REASONS:
        for what, chosen in (("wrong in every run", every_wrong), ("right in every run", every_right)):
            rows = chosen & (reason == code)
            if rows.any():
                q = np.quantile(clip * clearance[rows], [0.1, 0.5, 0.9])
                print(f"  {name:21s} {what:19s} {rows.sum():6d}  smallest clearance (m) 10/50/90%: "
                      f"{q[0]:+.3f} / {q[1]:+.3f} / {q[2]:+.3f}")


if __name__ == "__main__":
    main()
