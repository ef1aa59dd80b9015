"""How two runs' labels differ (for example before and after a change to the label stages): their plan_check
arrays, matched by split and scene, read through the run manifests.

    python benchmarks/label_diff.py <run dir A> <run dir B>

Prints, per split, the scenes and proposals compared, the share whose reachable label and whose reason
differ, and both runs' reason shares. Scenes whose proposals differ in number are refused (different
grasps: nothing to compare)."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

REASONS = ("reachable", "no IK", "gripper", "path")


def plan_checks(run_dir: str) -> dict[tuple, str]:
    manifest = json.loads((Path(run_dir) / "manifest.json").read_text())
    return {(t.get("split"), t.get("scene")): t["path"] for t in manifest["tasks"] if t["stage"] == "plan_check"}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("run_a")
    parser.add_argument("run_b")
    args = parser.parse_args()
    import zarr

    a, b = plan_checks(args.run_a), plan_checks(args.run_b)
    for split in ("train", "val", "test"):
        scenes = sorted(k for k in a if k[0] == split and k in b)
        if not scenes:
            continue
        ra, rb = [], []
        for k in scenes:
            x, y = (np.asarray(zarr.open_group(run[k], mode="r")["reason"]) for run in (a, b))
            if x.shape != y.shape:
                raise SystemExit(f"{split} scene {k[1]}: {x.size} proposals in {args.run_a}, {y.size} in {args.run_b}")
            ra.append(x)
            rb.append(y)
        ra, rb = np.concatenate(ra), np.concatenate(rb)
        shares = lambda r: " / ".join(f"{100 * (r == i).mean():.1f}" for i in range(len(REASONS)))  # noqa: E731
        print(f"{split}: {len(scenes)} scenes, {ra.size} proposals; reachable differs {100 * ((ra == 0) != (rb == 0)).mean():.2f}%, "
              f"reason differs {100 * (ra != rb).mean():.2f}%; shares {' / '.join(REASONS)}: A {shares(ra)}, B {shares(rb)}")


if __name__ == "__main__":
    main()
