"""The Hydra app: `python -m pipeline +experiment=tabletop_mugs [key=value ...]`."""
from __future__ import annotations

import json
import logging
import os
import sys
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

import hydra
from omegaconf import DictConfig

from pipeline.engine.graph import upstream_of
from pipeline.engine.execute import ExecutorError, Runtime, TaskFailed, run_tasks, stage_summary, thread_counts
from pipeline.layout import build_tasks
from pipeline.schema import plain_config
from pipeline.engine.store import Store, StoreError
from pipeline.sweep import ROW_STATUS
from pipeline.validate import ConfigError, validate_config, validate_environment, validate_robot

log = logging.getLogger("pipeline")


@dataclass
class PreparedRun:
    """A validated run, ready to execute: its tasks, its store and how to run them."""
    config: dict
    run_dir: Path
    store: Store
    tasks: list
    runtime: Runtime


def prepare(config: dict, run_dir: Path) -> PreparedRun:
    """Validate (before the store is touched) and build the run's tasks."""
    from pipeline.stages import REGISTRY_REF  # registers the stages

    validate_config(config, robot=False, environment=False)
    store_cfg = config["store"]
    store = Store(store_cfg["root"], store_cfg.get("storage_options") or {})
    tasks = cut_at(build_tasks(config), config.get("until"))
    if bool(store_cfg.get("audit", False)) or not all_cached(store, tasks):
        # before the store is touched; needless (~4 s and ~1.2 s) when nothing computes
        validate_environment(config)
        validate_robot(config)
    store.prepare(clean_tmp_after_s=store_cfg.get("clean_tmp_after_s", 3600))
    executor = config["executor"]
    runtime = Runtime(store_root=str(store.root), device=str(config["device"]), log_dir=str(run_dir / "logs"),
                      storage_options=store_cfg.get("storage_options") or {},
                      verify=bool(store_cfg.get("verify", True)), audit=bool(store_cfg.get("audit", False)),
                      aggregate_device=executor.get("train_device"), registry=REGISTRY_REF,
                      **thread_counts(executor))
    return PreparedRun(config, run_dir, store, tasks, runtime)


def cut_at(tasks: list, until) -> list:
    """`until`: a stage name or a list of them (null: every stage); the run computes those stages and what
    they read, nothing downstream (`until=encode`: the labelled, encoded scenes without training)."""
    if until in (None, "", []):
        return tasks
    names = [until] if isinstance(until, str) else list(until)
    known = list(dict.fromkeys(t.stage for t in tasks))
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ConfigError(f"until: {', '.join(map(repr, unknown))} is no stage of this run (its stages: "
                          f"{', '.join(known)})")
    return upstream_of(tasks, set(names))


def run(config: dict, run_dir: Path) -> dict:
    """Validate, build the graph, execute, write the manifest; returns the manifest."""
    prepared = prepare(config, run_dir)
    started = time.perf_counter()
    timings: dict = {}
    records = run_tasks(prepared.tasks, prepared.runtime, config["executor"],
                        progress=bool(config.get("progress", True)), timings=timings)
    return finish(prepared, records, timings, time.perf_counter() - started)


def finish(prepared: PreparedRun, records: list[dict], timings: dict, seconds: float) -> dict:
    """Write the run's manifest (atomically) and log its summary; returns the manifest."""
    config, store, run_dir = prepared.config, prepared.store, prepared.run_dir
    metrics = None
    for record in records:
        if record["stage"] == "evaluate":
            metrics = store.open("evaluate", record["key"], check=False).attrs["metrics"]
    manifest = {"store": str(store.root), "name": config.get("name"), "config": config, "tasks": records,
                "metrics": metrics, **timings, "seconds": seconds}
    run_dir.mkdir(parents=True, exist_ok=True)
    tmp = run_dir / ".manifest.json.tmp"
    tmp.write_text(json.dumps(manifest, indent=1, allow_nan=False))
    os.replace(tmp, run_dir / "manifest.json")
    for line in stage_summary(records):
        log.info(line)
    for line in proposal_warnings(store, records):
        tell(logging.WARNING, f"warning: {line}")
    if metrics is not None:
        log.info(f"[{config.get('name')}] accuracy {_fmt(metrics['accuracy'])}  safety "
                 f"{_fmt(metrics['safety'])}  recall {_fmt(metrics.get('recall'))}  "
                 f"proposals {metrics['n_proposals']}  ({manifest['seconds']:.1f} s)")
    return manifest


def tell(level: int, message: str) -> None:
    """A warning or error: on stderr (where a user and the tests look for it), and into the job's log
    file (Hydra's file handler), without a second copy through the console handler on stdout."""
    print(message, file=sys.stderr, flush=True)
    record = log.makeRecord(log.name, level, __file__, 0, message, None, None)
    for handler in logging.getLogger().handlers:
        if isinstance(handler, logging.FileHandler):
            handler.handle(record)


def all_cached(store: Store, tasks) -> bool:
    """Whether every task's artifact passes the cheap check (stops at the first that does not). A store in
    a foreign format, or one that cannot be read, counts as not cached: `store.prepare` then names the problem."""
    try:
        return all(store.check(task.stage, task.key) == [] for task in tasks)
    except (StoreError, OSError):
        return False


def proposal_warnings(store: Store, records: list[dict]) -> list[str]:
    """Say so when a split has no grasp proposals at all (e.g. a camera that sees no object): the run goes
    through, but a model trained on nothing, or metrics over nothing, must not pass unnoticed."""
    out = []
    for record in records:
        if record["stage"] not in ("train", "evaluate"):
            continue
        attrs = store.open(record["stage"], record["key"], check=False).attrs
        n = attrs.get("n_proposals") if record["stage"] == "train" else (attrs.get("metrics") or {}).get("n_proposals")
        if n == 0:
            split = "train" if record["stage"] == "train" else "test"
            scenes = sum(1 for r in records if r["stage"] == "grasps" and r["split"] == split)
            what = ("the model was trained on nothing" if split == "train"
                    else "accuracy and safety are undefined")
            out.append(f"0 grasp proposals in all {scenes} {split} scenes (does the camera see any object? "
                       f"check camera.eye / camera.target): {what}")
    return out


def _fmt(value) -> str:
    return "n/a" if value is None else f"{value:.3f}"


EXPECTED_ERRORS = (ConfigError, StoreError, TaskFailed, ExecutorError, KeyError, FileNotFoundError)
EXIT_ERROR = 2  # a bad config, store or task: the message names the culprit
EXIT_CRASH = 1  # anything else (a bug): the traceback is in the row's status file and on stderr


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def main(cfg: DictConfig) -> None:
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    hydra_cfg = HydraConfig.get()
    run_dir = Path(hydra_cfg.runtime.output_dir)
    in_sweep = hydra_cfg.mode == RunMode.MULTIRUN
    started = time.perf_counter()
    try:
        # Plain data before anything reaches a task: resolvers such as ${hydra:...} do not work in workers.
        config = plain_config(cfg, resolve=True)
        if in_sweep and config.get("sweep_rows") == "shared":
            from pipeline.shared_rows import defer

            # validated and planned now; computed at the sweep's end, all rows in one graph
            defer(prepare(config, run_dir), int(hydra_cfg.job.num), list(hydra_cfg.overrides.task), started)
            return
        run(config, run_dir)
    except Exception as err:
        expected = isinstance(err, EXPECTED_ERRORS)
        status = EXIT_ERROR if expected else EXIT_CRASH
        if not in_sweep:
            if not expected:
                raise  # a bug: the traceback, as Python prints it
            tell(logging.ERROR, f"error: {err}")
            sys.exit(status)
        # In a sweep one bad row must not end the others: record it, and let the sweep's end report it
        # (pipeline.sweep.SweepSummary, which exits non-zero). Hydra's runner does not catch SystemExit.
        detail = str(err) if expected else traceback.format_exc()
        tell(logging.ERROR, f"error: row {hydra_cfg.job.num} ({' '.join(hydra_cfg.overrides.task)}): {detail}")
        write_row_status(run_dir, int(hydra_cfg.job.num), list(hydra_cfg.overrides.task), "failed",
                         time.perf_counter() - started, error=f"{type(err).__name__}: {err}", exit_status=status,
                         traceback=None if expected else detail, config=_plain(cfg))
        return
    if in_sweep:
        write_row_status(run_dir, int(hydra_cfg.job.num), list(hydra_cfg.overrides.task), "ok",
                         time.perf_counter() - started)


def _plain(cfg: DictConfig):
    try:
        return plain_config(cfg, resolve=True)
    except Exception:  # an unresolvable interpolation may be the row's very error
        return plain_config(cfg, resolve=False)


def write_row_status(run_dir: Path, num: int, overrides: list[str], status: str, seconds: float, **fields) -> None:
    """`row.json` in a sweep row's folder: what the sweep summary reads (written atomically)."""
    row = {"num": num, "overrides": overrides, "status": status,
           "run_dir": str(run_dir), "seconds": seconds, **{k: v for k, v in fields.items() if v is not None}}
    run_dir.mkdir(parents=True, exist_ok=True)
    tmp = run_dir / ".row.json.tmp"
    tmp.write_text(json.dumps(row, indent=1))
    os.replace(tmp, run_dir / ROW_STATUS)


if __name__ == "__main__":
    main()
