"""Wall time of a sweep whose rows share their labels: the rows one after another (sweep_rows=sequential)
against all rows in one graph (sweep_rows=shared), each into a fresh store.

    python benchmarks/bench_sweep_rows.py [--rows baseline=none,blind] [override ...]

Default rows: tabletop_mugs and its depth-blanked baseline at a reduced size (20 train / 4 val / 4 test
scenes, 3 epochs), so that the run takes minutes on 2 cores. Prints, per mode: the sweep's wall time
(the whole `python -m pipeline -m` process), tasks computed in all rows together, and whether any
artifact was computed twice; then asserts that both stores hold the same bytes."""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
DEFAULT = ["+experiment=tabletop_mugs", "scene.n_train=20", "scene.n_val=4", "scene.n_test=4", "train.max_epochs=3"]


def sweep(base: Path, mode: str, rows: str, overrides: list[str]) -> dict:
    store, sweep_dir = base / mode / "store", base / mode / "sweep"
    started = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "pipeline", "-m", *overrides, rows, f"sweep_rows={mode}",
                           "progress=false", f"store.root={store}", f"hydra.sweep.dir={sweep_dir}"],
                          cwd=ROOT, capture_output=True, text=True)
    seconds = time.perf_counter() - started
    if proc.returncode != 0:
        raise SystemExit(f"{mode} sweep failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    manifests = [json.loads(p.read_text()) for p in sorted(sweep_dir.glob("*/manifest.json"))]
    computed = [(t["stage"], t["key"]) for m in manifests for t in m["tasks"] if t["status"] == "computed"]
    return {"seconds": seconds, "rows": len(manifests), "computed": len(computed),
            "computed_twice": len(computed) - len(set(computed)), "store": store,
            "metrics": [m["metrics"]["accuracy"] for m in manifests]}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--rows", default="baseline=none,blind", help="the swept override")
    parser.add_argument("overrides", nargs="*", default=DEFAULT)
    args = parser.parse_args()
    from tests.pipeline.test_faults import snapshot

    with tempfile.TemporaryDirectory(prefix="bench-sweep-rows-") as tmp:
        results = {mode: sweep(Path(tmp), mode, args.rows, args.overrides) for mode in ("sequential", "shared")}
        same = snapshot(results["sequential"]["store"]) == snapshot(results["shared"]["store"])
    print(f"rows: {' '.join(args.overrides)} {args.rows}")
    print("| sweep_rows | wall time | rows | tasks computed (all rows) | computed twice | accuracies |")
    print("|---|---:|---:|---:|---:|---|")
    for mode, r in results.items():
        print(f"| {mode} | {r['seconds']:.1f} s | {r['rows']} | {r['computed']} | {r['computed_twice']} | "
              f"{', '.join(f'{a:.3f}' for a in r['metrics'])} |")
    print(f"same bytes in both stores: {same}")
    if not same:
        raise SystemExit("the two stores differ")


if __name__ == "__main__":
    main()
