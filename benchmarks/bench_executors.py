"""The main job's label phase under each local executor, cold, from the command line a user types.

    python benchmarks/bench_executors.py [--scenes 60] [--executors threads processes sync] [--rounds 1]

Each round runs `python -m pipeline +experiment=tabletop_mugs scene.n_train=N scene.n_val=2 scene.n_test=2
train.max_epochs=1 executor=E` into a fresh store (the per-robot disk cache, ~/.cache/reachfcn, stays warm, as
on a user's second run) and reports the process's wall time, the run's own seconds, and from its manifest
the per-scene task seconds of the label stages and the wall time the labels took: from the run's start to
the end of its last per-scene task (the manifest's `seconds` minus train and evaluate). One training epoch
only, so that the labels are most of what is timed. Executors interleave within a round.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PER_SCENE = ("scene", "grasps", "ik", "prune", "plan_check", "reference", "render", "encode", "path")


def run_once(executor: str, scenes: int, base: Path) -> dict:
    store, run_dir = base / f"store-{executor}", base / f"run-{executor}"
    cmd = [sys.executable, "-m", "pipeline", "+experiment=tabletop_mugs", f"scene.n_train={scenes}", "scene.n_val=2",
           "scene.n_test=2", "train.max_epochs=1", f"executor={executor}", f"store.root={store}",
           f"hydra.run.dir={run_dir}", "progress=false"]
    start = time.perf_counter()
    subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, text=True)
    wall = time.perf_counter() - start
    manifest = json.loads((run_dir / "manifest.json").read_text())
    tasks = [t for t in manifest["tasks"] if t["status"] == "computed"]
    aggregate = sum(t["seconds"] for t in tasks if t["stage"] in ("train", "evaluate"))
    per_scene = {s: [t["seconds"] for t in tasks if t["stage"] == s] for s in PER_SCENE}
    n_scenes = len(per_scene["scene"])
    return {"executor": executor, "wall_s": wall, "run_s": manifest["seconds"],
            "labels_wall_s": manifest["seconds"] - aggregate,
            "task_s_per_scene": sum(sum(v) for k, v in per_scene.items() if k != "reference") / max(1, n_scenes),
            "per_stage": {k: sum(v) / len(v) for k, v in per_scene.items() if v}, "scenes": n_scenes}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", type=int, default=60)
    parser.add_argument("--executors", nargs="+", default=["threads", "processes"])
    parser.add_argument("--rounds", type=int, default=1)
    parser.add_argument("--json")
    args = parser.parse_args()
    results = []
    for round_ in range(args.rounds):
        for executor in args.executors:
            with tempfile.TemporaryDirectory() as tmp:
                r = run_once(executor, args.scenes, Path(tmp))
            r["round"] = round_
            results.append(r)
            stages = ", ".join(f"{k} {v:.3f}" for k, v in r["per_stage"].items())
            print(f"round {round_} {executor:9s} wall {r['wall_s']:6.1f} s  run {r['run_s']:6.1f} s  labels "
                  f"{r['labels_wall_s']:6.1f} s for {r['scenes']} scenes ({r['labels_wall_s'] / r['scenes']:.3f} s "
                  f"wall per scene)  task seconds per scene {r['task_s_per_scene']:.3f} ({stages})", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
