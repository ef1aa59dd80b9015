"""Per-stage seconds per scene and labelling throughput of a finished run, from its manifest alone.

    python benchmarks/run_stage_seconds.py <run dir or manifest.json>

For every per-scene stage: how many of its tasks computed, their mean seconds (the manifest's whole task
time: store checks, input reads, the stage, checksummed writes), and, over the computed scenes, grasps/s =
their proposals / the summed seconds of ik + prune + plan_check, beside the seed's 20.9 grasps/s. Run it
on the manifest of a cold run (`python -m pipeline +experiment=tabletop_mugs store.root=<empty store>`)
to measure the run users start."""
from __future__ import annotations

import json
import sys
from collections import defaultdict
from pathlib import Path

import zarr

SEED_GRASPS_PER_S = 3963 / 189.4
LABEL_STAGES = ("ik", "prune", "plan_check")


def main(path: str) -> None:
    manifest_path = Path(path) / "manifest.json" if Path(path).is_dir() else Path(path)
    tasks = json.loads(manifest_path.read_text())["tasks"]
    per_stage: dict[str, list[float]] = defaultdict(list)
    label_seconds: dict[tuple, float] = defaultdict(float)
    grasps_tasks = {}
    for t in tasks:
        if t["status"] != "computed" or t.get("scene") is None:
            continue
        per_stage[t["stage"]].append(float(t["seconds"]))
        where = (t["split"], t["scene"])
        if t["stage"] in LABEL_STAGES:
            label_seconds[where] += float(t["seconds"])
        if t["stage"] == "grasps":
            grasps_tasks[where] = t["path"]
    print(f"{manifest_path}")
    total = 0.0
    for stage, seconds in per_stage.items():
        mean = sum(seconds) / len(seconds)
        total += mean if stage != "reference" else 0.0
        print(f"  {stage:12s} {len(seconds):5d} computed, {mean:.3f} s per scene")
    print(f"  sum of per-scene stages (without reference): {total:.3f} s per scene")
    scenes = [w for w in label_seconds if w in grasps_tasks and all(
        any(t["stage"] == s and (t["split"], t["scene"]) == w and t["status"] == "computed" for t in tasks)
        for s in LABEL_STAGES)]
    proposals = sum(int(zarr.open_group(grasps_tasks[w], mode="r").attrs["n_proposals"]) for w in scenes)
    seconds = sum(label_seconds[w] for w in scenes)
    if seconds > 0:
        print(f"  labels: {proposals} proposals over {len(scenes)} scenes in {seconds:.1f} task-seconds of "
              f"{' + '.join(LABEL_STAGES)} = {proposals / seconds:.0f} grasps/s (the seed: {SEED_GRASPS_PER_S:.1f})")


if __name__ == "__main__":
    main(sys.argv[1])
