"""The end of a Hydra multirun: one summary of its rows, and a non-zero exit when any row failed.

Each row writes `row.json` into its own folder (pipeline.__main__.write_row_status): its overrides, its
status ("ok" | "failed"), its error and exit status. A failing row returns normally to Hydra, so the
launcher goes on with the other rows; this callback then reads every row's status, writes
`sweep_summary.json` into the sweep folder, logs one line per failed row and exits with status 1 if any
row failed (or wrote no status at all: killed, or crashed before it could).
"""
from __future__ import annotations

import json
import logging
import os
import sys
from pathlib import Path

from hydra.experimental.callback import Callback

ROW_STATUS = "row.json"
log = logging.getLogger("pipeline.sweep")


def read_rows(sweep_dir: Path) -> list[dict]:
    rows = []
    for path in sorted(sweep_dir.glob(f"**/{ROW_STATUS}")):
        try:
            rows.append(json.loads(path.read_text()))
        except (OSError, json.JSONDecodeError) as err:
            rows.append({"num": None, "overrides": [], "status": "failed", "run_dir": str(path.parent),
                         "error": f"unreadable {path}: {err}"})
    return sorted(rows, key=lambda r: (r["num"] is None, r["num"] or 0))


def summarise(rows: list[dict], n_launched: int | None = None) -> dict:
    failed = [r for r in rows if r["status"] != "ok"]
    missing = max(0, (n_launched or 0) - len(rows))
    return {"n_rows": max(len(rows), n_launched or 0), "n_ok": len(rows) - len(failed), "n_failed": len(failed),
            "n_without_status": missing, "failed": failed, "rows": rows}


class SweepSummary(Callback):
    def __init__(self) -> None:
        self.n_launched = 0

    def on_job_start(self, config, **kwargs) -> None:  # called in the launching process by the basic launcher
        self.n_launched += 1

    def on_multirun_end(self, config, **kwargs) -> None:
        from pipeline.shared_rows import run_deferred

        run_deferred()  # sweep_rows=shared: the rows' one graph runs now
        sweep_dir = Path(config.hydra.sweep.dir)
        rows = [r for r in read_rows(sweep_dir)  # not a row of an earlier sweep into the same folder
                if r["num"] is None or not self.n_launched or r["num"] < self.n_launched]
        summary = summarise(rows, self.n_launched)
        sweep_dir.mkdir(parents=True, exist_ok=True)
        tmp = sweep_dir / ".sweep_summary.json.tmp"
        tmp.write_text(json.dumps(summary, indent=1))
        os.replace(tmp, sweep_dir / "sweep_summary.json")
        line = (f"sweep: {summary['n_rows']} rows, {summary['n_ok']} ok, {summary['n_failed']} failed"
                + (f", {summary['n_without_status']} without a status" if summary["n_without_status"] else "")
                + f" ({sweep_dir / 'sweep_summary.json'})")
        print(line, file=sys.stderr)
        for row in summary["failed"]:
            print(f"  failed row {row['num']}: {' '.join(row['overrides'])}: exit {row.get('exit_status')}: "
                  f"{row.get('error')}", file=sys.stderr)
        if summary["n_failed"] or summary["n_without_status"]:
            sys.exit(1)
