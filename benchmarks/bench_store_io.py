"""What a label task pays to write its artifact and to read its inputs: zarr's API against the store's direct
writer and reader (pipeline/engine/store.py), on a finished run's artifacts.

    python benchmarks/bench_store_io.py <run dir> [--artifacts 20] [--rounds 3]

For each per-scene stage, the first `--artifacts` artifacts of the run's manifest are loaded once (arrays and
attributes), then written into a temp folder by each writer and read back by each reader, `--rounds` times
interleaved; the best round's milliseconds per artifact are printed. The two writers' files are compared byte
for byte (they must be equal), and each reader's arrays against the originals."""
from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

STAGES = ("scene", "grasps", "ik", "prune", "render", "plan_check", "encode", "path")


def _files(root: Path) -> dict[str, bytes]:
    return {os.path.relpath(os.path.join(d, f), root): Path(d, f).read_bytes() for d, _, fs in os.walk(root) for f in fs}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("run_dir")
    parser.add_argument("--artifacts", type=int, default=20)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    import zarr

    from benchmarks.stored_run import StoredRun
    from pipeline.engine.store import _DirectReader, _write_group_direct, _write_group_zarr

    run = StoredRun(args.run_dir)
    scratch = Path(tempfile.mkdtemp(prefix="bench-store-io-"))
    print(f"{'stage':<11} {'arrays':>6} {'write zarr':>11} {'write direct':>13} {'read zarr':>10} {'read direct':>12}  (ms an artifact, best of {args.rounds})")
    totals = np.zeros(4)
    try:
        for stage in STAGES:
            rows = run.rows(stage, limit=args.artifacts)
            if not rows:
                continue
            loaded = []
            for row in rows:
                group = zarr.open_group(row["path"], mode="r")
                arrays = {name: (np.asarray(group[name][...]), tuple(group[name].metadata.dimension_names or ()))
                          for name in sorted(group.attrs["checksums"])}
                loaded.append((arrays, dict(group.attrs)))
            best = np.full(4, np.inf)
            for r in range(args.rounds):
                seconds = np.zeros(4)
                for i, (arrays, attrs) in enumerate(loaded):
                    targets = scratch / f"{stage}-{r}-{i}-zarr", scratch / f"{stage}-{r}-{i}-direct"
                    for column, (writer, target) in enumerate(zip((_write_group_zarr, _write_group_direct), targets)):
                        started = time.perf_counter()
                        writer(str(target), arrays, attrs)
                        seconds[column] += time.perf_counter() - started
                    if _files(targets[0]) != _files(targets[1]):
                        raise SystemExit(f"{stage}: the two writers' files differ ({rows[i]['path']})")
                    started = time.perf_counter()
                    group = zarr.open_group(str(targets[0]), mode="r")
                    via_zarr = {name: np.asarray(group[name][...]) for name in arrays}
                    seconds[2] += time.perf_counter() - started
                    started = time.perf_counter()
                    reader = _DirectReader(targets[0])
                    direct = {name: reader.read(name) for name in arrays}
                    seconds[3] += time.perf_counter() - started
                    for name, (array, _) in arrays.items():
                        if not (np.array_equal(via_zarr[name], array, equal_nan=True)
                                and np.array_equal(direct[name], array, equal_nan=True)):
                            raise SystemExit(f"{stage}: array {name} read back differs")
                best = np.minimum(best, seconds / len(loaded))
            totals += best
            n_arrays = len(loaded[0][0])
            print(f"{stage:<11} {n_arrays:>6} " + " ".join(f"{v * 1000:>{w}.1f}" for v, w in zip(best, (11, 13, 10, 12))))
        print(f"{'all stages':<11} {'':>6} " + " ".join(f"{v * 1000:>{w}.1f}" for v, w in zip(totals, (11, 13, 10, 12))))
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


if __name__ == "__main__":
    main()
