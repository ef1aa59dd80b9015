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
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

REASONS = ((0, "reachable"), (3, "path collision"), (2, "gripper in collision"))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("run_dirs", nargs="+")
    args = parser.parse_args()
    import zarr

    from benchmarks.stored_run import StoredRun

    runs = [StoredRun(run_dir) for run_dir in args.run_dirs]
    first = runs[0]
    test_rows = [first.rows(stage, "test") for stage in ("grasps", "path", "plan_check")]  # each in scene order
    if len({tuple(t["scene"] for t in rows) for rows in test_rows}) != 1:
        raise SystemExit(f"{first.name}: its grasps, path and plan_check tasks cover different test scenes")
    images = [np.asarray(run.artifact("evaluate")["p"][...]) for run in runs]  # [test scenes, H, W] each
    for run, image in zip(runs, images):
        if len(image) != len(test_rows[0]):
            raise SystemExit(f"{run.name}: {len(image)} test scenes, {first.name} has {len(test_rows[0])}")
    y, reason, clearance, p = [], [], [], []
    for i, (grasps, path, plan_check) in enumerate(zip(*test_rows)):
        uv = np.asarray(zarr.open_group(grasps["path"], mode="r")["uv"][...])
        labels = zarr.open_group(plan_check["path"], mode="r")
        y.append(np.asarray(labels["reachable"][...], dtype=bool))
        reason.append(np.asarray(labels["reason"][...]))
        channels = np.asarray(zarr.open_group(path["path"], mode="r")["channels"][...])  # [n, 12]: gap, shell, clearance x 4
        if channels.shape[1] < 12:
            raise SystemExit(f"{first.name}: its path channels have no clearance group (model.path_clearance)")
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
