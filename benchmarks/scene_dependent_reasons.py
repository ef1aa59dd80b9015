"""Accuracy on a finished run's scene-dependent test proposals, by the label's reason.

    python benchmarks/scene_dependent_reasons.py <run dir> [<run dir> ...]

Reads each run's evaluate artifact (proposals/p, reachable, reason, reference: the object-alone label) through
its manifest and prints, at p = 0.5, the accuracy on all test proposals, on the scene-dependent ones (label !=
reference) and on those by reason (0 reachable, 2 gripper in collision, 3 path in collision). Writes nothing."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

REASONS = ((0, "reachable"), (1, "no IK"), (2, "gripper"), (3, "path"))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("run_dirs", nargs="+")
    args = parser.parse_args()
    from benchmarks.stored_run import StoredRun

    for run in args.run_dirs:
        group = StoredRun(run).artifact("evaluate")["proposals"]
        p, y, reason, reference = (np.asarray(group[k][...]) for k in ("p", "reachable", "reason", "reference"))
        y = y.astype(bool)
        right = (p >= 0.5) == y
        dependent = reference.astype(bool) != y
        parts = [f"{run}: all {100 * right.mean():.1f}, scene-dependent {100 * right[dependent].mean():.1f} "
                 f"(of {dependent.sum()})"]
        for code, name in REASONS:
            where = dependent & (reason == code)
            if where.any():
                parts.append(f"{name} {100 * right[where].mean():.1f} (of {where.sum()})")
        print("; ".join(parts))


if __name__ == "__main__":
    main()
