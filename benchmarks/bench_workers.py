"""Labelling throughput with one and with two local dask.distributed workers (one thread each).

    python benchmarks/bench_workers.py [--scenes 12 --workers 1 2 --json out.json] [hydra overrides ...]

Runs the label stages (scene, grasps, ik, prune, plan_check; no render, no training) of N scenes of the
default configuration (scale=cpu: 160x120, every proposal) through the pipeline's own graph builder and
executor (pipeline/engine/execute.py), each worker count on a LocalCluster of its own and into a fresh store.
The workers are warmed (imports, one tiny IK) before the clock starts, so the figure is steady-state
throughput; cluster start-up is reported separately. Prints seconds, scenes/s, grasps/s and the speedup."""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
LABEL_STAGES = ("scene", "grasps", "ik", "prune", "plan_check")


def _warm() -> bool:
    """Import everything a label task needs, in the worker, before timing."""
    import numpy as np
    import torch

    import pipeline.stages  # noqa: F401
    from components.collision import RobotCollisionChecker  # noqa: F401
    from components.robot.ik import IKParams, solve_ik
    from components.robot.model import RobotModel, RobotSpec
    from omegaconf import OmegaConf

    torch.set_num_threads(1)
    spec = RobotSpec.from_config(OmegaConf.to_container(OmegaConf.load(ROOT / "conf" / "robot" / "panda.yaml")))
    model = RobotModel(spec)
    pose = model.tcp_pose(torch.as_tensor(spec.q_start, dtype=torch.float32)[None]).numpy().astype(np.float64)
    solve_ik(model, pose, IKParams())
    return True


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--scenes", type=int, default=12, help="train scenes to label")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("overrides", nargs="*", help="hydra overrides, e.g. camera.width=320 camera.height=240")
    args = parser.parse_args()

    from pipeline.schema import compose_config

    import pipeline.stages  # noqa: F401
    from pipeline.engine.execute import Runtime, build_graph, open_cluster, run_on_client
    from pipeline.layout import build_tasks
    from pipeline.engine.store import Store

    config = compose_config([f"scene.n_train={args.scenes}", "scene.n_test=1", "++scene.n_val=0",
                             "store.root=/tmp/unused", *args.overrides])
    tasks = [t for t in build_tasks(config) if t.stage in LABEL_STAGES and t.labels["split"] == "train"]
    n_scenes = sum(1 for t in tasks if t.stage == "scene")
    results = []
    for workers in args.workers:
        executor = {"name": "distributed", "n_workers": workers, "threads_per_worker": 1, "dashboard_address": ":0"}
        with tempfile.TemporaryDirectory(prefix="bench-workers-") as folder:
            store = Store(Path(folder) / "store")
            store.prepare()
            runtime = Runtime(store_root=str(store.root), device="cpu", threads_per_task=1, threads_aggregate=1,
                              log_dir=None, verify=False, registry="pipeline.stages:REGISTRY")
            started = time.perf_counter()
            with open_cluster(executor) as client:
                client.run(_warm)
                ready = time.perf_counter()
                records = run_on_client(client, build_graph(tasks, runtime, executor), progress=False)
                seconds = time.perf_counter() - ready
            grasps = sum(store.open("grasps", r["key"], check=False).attrs["n_proposals"]
                         for r in records if r["stage"] == "grasps")
        assert all(r["status"] == "computed" for r in records)
        row = {"workers": workers, "threads_per_worker": 1, "scenes": n_scenes, "grasps": grasps,
               "seconds": seconds, "startup_seconds": ready - started, "scenes_per_s": n_scenes / seconds,
               "grasps_per_s": grasps / seconds}
        results.append(row)
        print(f"{workers} worker(s) x 1 thread: {seconds:7.2f} s for {n_scenes} scenes, {grasps} grasps  "
              f"({row['scenes_per_s']:.2f} scenes/s, {row['grasps_per_s']:.0f} grasps/s; start-up and warm-up "
              f"{row['startup_seconds']:.1f} s, not counted)", flush=True)
    base = results[0]
    for row in results[1:]:
        row["speedup"] = base["seconds"] / row["seconds"]
        print(f"speedup {row['workers']} vs {base['workers']} worker(s): {row['speedup']:.2f}x")
    if args.json:
        load = os.getloadavg() if hasattr(os, "getloadavg") else None
        args.json.write_text(json.dumps({"machine": platform.machine(), "cpus": os.cpu_count(), "load": load,
                                         "config": args.overrides, "results": results}, indent=1))


if __name__ == "__main__":
    main()
