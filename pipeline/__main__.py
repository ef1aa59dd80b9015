"""The Hydra app: `python -m pipeline +experiment=tabletop_mugs [key=value ...]`."""
from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf

from pipeline.execute import Runtime, TaskFailed, run_tasks, stage_summary
from pipeline.graph import build_tasks
from pipeline.store import Store, StoreError
from pipeline.validate import ConfigError, validate_config


def run(config: dict, run_dir: Path) -> dict:
    """Validate, build the graph, execute, write the manifest; returns the manifest."""
    import pipeline.stages  # noqa: F401  (registers the stages)

    validate_config(config)
    store = Store(config["store"]["root"])
    store.prepare()
    tasks = build_tasks(config)
    executor = config["executor"]
    workers = int(executor.get("n_workers") or 1)
    cores = os.cpu_count() or 1
    runtime = Runtime(store_root=str(store.root), device=str(config["device"]),
                      threads_per_task=max(1, cores // workers), threads_aggregate=cores,
                      log_dir=str(run_dir / "logs"))
    started = time.perf_counter()
    records = run_tasks(tasks, runtime, executor, progress=bool(config.get("progress", True)))
    metrics = None
    for record in records:
        if record["stage"] == "evaluate":
            metrics = store.open("evaluate", record["key"]).attrs["metrics"]
    manifest = {"store": str(store.root), "name": config.get("name"), "tasks": records, "metrics": metrics,
                "seconds": time.perf_counter() - started}
    run_dir.mkdir(parents=True, exist_ok=True)
    tmp = run_dir / ".manifest.json.tmp"
    tmp.write_text(json.dumps(manifest, indent=1, allow_nan=False))
    os.replace(tmp, run_dir / "manifest.json")
    for line in stage_summary(records):
        print(line)
    if metrics is not None:
        print(f"[{config.get('name')}] accuracy {metrics['accuracy']:.3f}  safety "
              f"{_fmt(metrics['safety'])}  recall {_fmt(metrics.get('recall'))}  "
              f"proposals {metrics['n_proposals']}  ({manifest['seconds']:.1f} s)")
    return manifest


def _fmt(value) -> str:
    return "n/a" if value is None else f"{value:.3f}"


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def main(cfg: DictConfig) -> None:
    from hydra.core.hydra_config import HydraConfig

    run_dir = Path(HydraConfig.get().runtime.output_dir)
    # Plain data before anything reaches a task: resolvers such as ${hydra:...} do not work in workers.
    config = OmegaConf.to_container(cfg, resolve=True)
    try:
        run(config, run_dir)
    except (ConfigError, StoreError, TaskFailed, KeyError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
