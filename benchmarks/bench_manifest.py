"""Labelling throughput as the run manifest counts it: the real CLI, then the manifest's seconds.

    python benchmarks/bench_manifest.py [--scenes 4] [--json out.json] [extra hydra overrides...]

Runs `python -m pipeline` in a fresh store on the standard scene's settings (default config, 640x480,
at most 4000 proposals per scene, `executor=sync`: one task at a time with both cores) for --scenes
train scenes, train scene 0 being the standard scene; render/encode/train/evaluate run too (one tiny
epoch on one test scene) but are not counted. For every train scene it prints the manifest's seconds
of ik, prune and plan_check (each task's whole time: store checks, input reads, the stage function,
checksummed writes, and the per-scene checker setup) and grasps/s = proposals / their sum, beside the
seed's 20.9 grasps/s. Scene 0 also pays the process's one-off costs (imports are not in task seconds;
the robot model and the disk-cached self-collision pairs, pair tables and sphere fits are);
REACHFCN_CACHE decides whether those come from the disk cache (run once to fill it)."""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
SEED_GRASPS_PER_S = 3963 / 189.4
LABEL_STAGES = ("ik", "prune", "plan_check")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--scenes", type=int, default=4)
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("overrides", nargs="*")
    args = parser.parse_args()
    from pipeline.engine.store import Store

    with tempfile.TemporaryDirectory(prefix="bench-manifest-") as folder:
        overrides = ["camera.width=640", "camera.height=480", "grasps.max_proposals=4000", f"scene.n_train={args.scenes}",
                     "scene.n_val=0", "scene.n_test=1", "train.max_epochs=1", "model.width=0.0625", "executor=sync",
                     "progress=false", f"store.root={folder}/store", f"hydra.run.dir={folder}/run", *args.overrides]
        started = time.perf_counter()
        subprocess.run([sys.executable, "-m", "pipeline", *overrides], cwd=ROOT, check=True,
                       stdout=subprocess.DEVNULL)
        wall = time.perf_counter() - started
        manifest = json.loads((Path(folder) / "run" / "manifest.json").read_text())
        store = Store(f"{folder}/store")
        rows = {}
        for record in manifest["tasks"]:
            if record["split"] != "train" or record["stage"] not in LABEL_STAGES + ("grasps",):
                continue
            row = rows.setdefault(record["scene"], {"scene": record["scene"]})
            if record["stage"] == "grasps":
                row["proposals"] = int(store.open("grasps", record["key"], check=False).attrs["n_proposals"])
            else:
                row[record["stage"]] = record["seconds"]
    rows = [rows[k] for k in sorted(rows)]
    print(f"manifest seconds, {args.scenes} train scenes at 640x480 (executor=sync); run wall time {wall:.1f} s")
    print(f"{'scene':>5} {'proposals':>9} {'ik':>7} {'prune':>7} {'plan':>7} {'total':>7} {'grasps/s':>9}")
    for row in rows:
        row["label_seconds"] = sum(row[s] for s in LABEL_STAGES)
        row["grasps_per_s"] = row["proposals"] / row["label_seconds"]
        print(f"{row['scene']:5d} {row['proposals']:9d} {row['ik']:7.3f} {row['prune']:7.3f} {row['plan_check']:7.3f} "
              f"{row['label_seconds']:7.3f} {row['grasps_per_s']:9.0f}")
    proposals = sum(r["proposals"] for r in rows)
    seconds = sum(r["label_seconds"] for r in rows)
    print(f"all   {proposals:9d} {'':23} {seconds:7.3f} {proposals / seconds:9.0f}   (seed: {SEED_GRASPS_PER_S:.1f} grasps/s)")
    if args.json:
        args.json.write_text(json.dumps({"rows": rows, "grasps_per_s": proposals / seconds, "wall_seconds": wall,
                                         "overrides": args.overrides, "load": os.getloadavg()}, indent=1))


if __name__ == "__main__":
    main()
