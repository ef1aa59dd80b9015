"""Would batch-norm statistics recomputed after training help? A finished run's trained model is evaluated
as trained and again after its BN running statistics are recomputed over N training scenes (a cumulative
average over batches of 5, the BN layers in train mode and everything else in eval mode, no gradients).

    python benchmarks/precise_bn.py <run dir> [--scenes 300]

Why: training runs at batch 5, so each BN layer's running statistics are an exponential average over the
last few dozen scenes, and the validation loss swings by up to 50% from one epoch to the next at a constant
rate. Prints accuracy at p = 0.5, at the validation-tuned threshold and AUROC on the test scenes, both
ways (the first line reproduces the run's own evaluate). Nothing is written to the store."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("run_dir")
    parser.add_argument("--scenes", type=int, default=300, help="training scenes the statistics are taken over")
    args = parser.parse_args()
    import torch
    import zarr

    from benchmarks.stored_run import StoredRun
    from components.evaluate.metrics import binary_metrics
    from components.evaluate.ranking import accuracy_threshold, auroc
    from components.learn.encode import blank_depth_channel
    from components.learn.train import _resolve_model, load_state_dict_bytes, predict_proba

    torch.set_num_threads(1)
    run = StoredRun(args.run_dir)
    trained = run.artifact("train")
    attrs = dict(trained.attrs)

    def scenes(role: str, n: int | None = None):
        groups = [zarr.open_group(row["path"], mode="r") for row in run.rows("encode", role=role, limit=n)]
        x = np.stack([np.asarray(g["x"]) for g in groups])
        if attrs.get("blank_depth"):
            blank_depth_channel(x)
        return x, np.stack([np.asarray(g["y"]) for g in groups]), np.stack([np.asarray(g["mask"]) for g in groups])

    test, val, (train_x, _, _) = scenes("test"), scenes("val"), scenes("train", args.scenes)

    def report(name: str, model) -> None:
        p, p_val = predict_proba(model, None, test[0]), predict_proba(model, None, val[0])
        threshold = accuracy_threshold(p_val, val[1], val[2]).threshold
        at_half = binary_metrics(p, test[1], test[2], threshold=0.5).accuracy
        tuned = binary_metrics(p, test[1], test[2], threshold=threshold).accuracy
        print(f"{name}: accuracy {100 * at_half:.1f} / tuned {100 * tuned:.1f} (threshold {threshold:.3f}) / "
              f"AUROC {100 * auroc(p, test[1], test[2]):.1f}")

    model = _resolve_model(load_state_dict_bytes(np.asarray(trained["checkpoint"]).tobytes()), attrs["model"])
    report(f"{args.run_dir} as trained", model)
    norms = [m for m in model.modules() if isinstance(m, torch.nn.modules.batchnorm._BatchNorm)]
    for norm in norms:
        norm.reset_running_stats()
        norm.momentum = None  # cumulative average over every batch below
    model.eval()
    for norm in norms:
        norm.train()
    order = np.random.default_rng(0).permutation(len(train_x))
    started = time.perf_counter()
    with torch.no_grad():
        for begin in range(0, len(order), 5):
            model(torch.from_numpy(np.ascontiguousarray(train_x[order[begin:begin + 5]], dtype=np.float32)))
    model.eval()
    print(f"{len(norms)} BN layers recomputed over {len(train_x)} training scenes in {time.perf_counter() - started:.1f} s")
    report(f"{args.run_dir} with recomputed BN statistics", model)


if __name__ == "__main__":
    main()
