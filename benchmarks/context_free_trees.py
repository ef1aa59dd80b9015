"""The strongest context-free baseline we can build cheaply: gradient-boosted trees on each proposal's
own input values, outside the pipeline, beside a finished run's own model.

    python benchmarks/context_free_trees.py <run dir with manifest.json> [<run dir> ...] [--json OUT]

Why: `baseline=context_free` (an MLP over the proposal pixels, trained like the FCN with the seed's focal
loss, alpha 0.25) could be a weak baseline for reasons of its own (the focal loss's down-weighting of
positives, SGD, 20 epochs) rather than because the proposal's own values do not decide the labels. Trees
with log-loss (sklearn's HistGradientBoostingClassifier, the number of rounds chosen on the validation scenes) fit a
per-proposal function with none of that, so where they too stay near the majority class the labels are
not a function of the proposal's own values, and a model's lead over them is context it reads.

Features per proposal (read at its pixel of the encode artifact, so exactly what the networks see there):
the 8 channels (depth, u', v', theta, sigma, normal) and the two point features (u' - 1/2) d, (v' - 1/2) d.
Train on the training scenes' proposals, choose the rounds on the validation scenes', score the test scenes'
at p >= 0.5: accuracy, safety, recall, on the scene-dependent subset (reference label != label) and the
rest, and "blocked by the scene?" (balanced accuracy on the proposals reachable with their own object
alone). The run's own model is scored on the same proposals from its evaluate artifact.
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
import zarr

from components.evaluate.breakdown import blocked_by_scene, proposal_breakdown


def _rows(manifest: dict, stage: str, role: str) -> dict[int, str]:
    """scene index -> artifact path of a per-scene stage for one role."""
    return {t["scene"]: t["path"] for t in manifest["tasks"] if t["stage"] == stage and t.get("role") == role}


def proposal_table(manifest: dict, role: str, with_reference: bool) -> dict[str, np.ndarray]:
    """Per proposal of a role's scenes (scenes in index order, grasps order inside): features, label, reason,
    reference label (where asked) and scene."""
    grasps, labels, encoded = (_rows(manifest, s, role) for s in ("grasps", "plan_check", "encode"))
    reference = _rows(manifest, "reference", role) if with_reference else {}
    out: dict[str, list] = {"x": [], "y": [], "reason": [], "reference": [], "scene": []}
    for scene in sorted(encoded):
        uv = np.asarray(zarr.open_group(grasps[scene], mode="r")["uv"][...], dtype=np.int64)
        x = np.asarray(zarr.open_group(encoded[scene], mode="r")["x"][...])  # [8, H, W]
        own = x[:, uv[:, 1], uv[:, 0]].T  # [m, 8]
        depth, u, v = own[:, 0], own[:, 1], own[:, 2]
        out["x"].append(np.column_stack([own, (u - 0.5) * depth, (v - 0.5) * depth]))
        label = zarr.open_group(labels[scene], mode="r")
        out["y"].append(np.asarray(label["reachable"][...], dtype=bool))
        out["reason"].append(np.asarray(label["reason"][...], dtype=np.uint8))
        if with_reference:
            out["reference"].append(np.asarray(zarr.open_group(reference[scene], mode="r")["reachable"][...], dtype=bool))
        out["scene"].append(np.full(len(uv), scene))
    return {k: np.concatenate(v) if v else None for k, v in out.items()}


def summary(p: np.ndarray, test: dict) -> dict:
    b = proposal_breakdown(p, test["y"], test["reason"], test["reference"])
    yp = p >= 0.5
    from components.evaluate.ranking import auroc

    return {"accuracy": float((yp == test["y"]).mean()),
            "auroc": auroc(p[None], test["y"][None].astype(np.uint8), np.ones((1, len(p)), dtype=bool)),
            "safety": float(test["y"][yp].mean()) if yp.any() else None,
            "recall": float(yp[test["y"]].mean()) if test["y"].any() else None,
            "scene_dependent_accuracy": b["scene_dependent"]["accuracy"],
            "scene_independent_accuracy": b["scene_independent"]["accuracy"],
            "blocked_balanced": (blocked_by_scene(p, test["y"], test["reference"]) or {}).get("balanced_accuracy"),
            "by_reason": {k: v["accuracy"] for k, v in b["by_reason"].items()}}


def run_model_p(manifest: dict) -> np.ndarray | None:
    """The run's own model's test probabilities per proposal (its evaluate artifact, grasps order)."""
    rows = [t for t in manifest["tasks"] if t["stage"] == "evaluate"]
    if not rows:
        return None
    return np.asarray(zarr.open_group(rows[0]["path"], mode="r")["proposals/p"][...], dtype=np.float64)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dirs", nargs="+")
    parser.add_argument("--json", help="write the results here as JSON")
    args = parser.parse_args(argv)
    from sklearn.ensemble import HistGradientBoostingClassifier

    results = []
    for run_dir in args.run_dirs:
        manifest = json.load(open(f"{run_dir}/manifest.json"))
        train, val = proposal_table(manifest, "train", False), proposal_table(manifest, "val", False)
        test = proposal_table(manifest, "test", True)
        started = time.perf_counter()
        # the number of boosting rounds chosen on the validation scenes (their own objects), not on a
        # random slice of training rows as sklearn's early stopping would. Boosting is sequential (no
        # subsampling here), so one 400-round fit holds the 50-, 100- and 200-round models as its stages.
        rounds = (50, 100, 200, 400)
        trees = HistGradientBoostingClassifier(max_iter=rounds[-1], learning_rate=0.1, early_stopping=False,
                                               random_state=0).fit(train["x"], train["y"])
        best, best_loss = None, np.inf
        for n, proba in enumerate(trees.staged_predict_proba(val["x"]), start=1):
            if n not in rounds:
                continue
            q = np.clip(proba[:, 1], 1e-6, 1 - 1e-6)
            loss = float(-np.mean(val["y"] * np.log(q) + (~val["y"]) * np.log(1 - q)))
            if loss < best_loss:
                best, best_loss = n, loss
        p_trees = next(proba for n, proba in enumerate(trees.staged_predict_proba(test["x"]), start=1)
                       if n == best)[:, 1]
        seconds = time.perf_counter() - started
        row = {"run": run_dir, "n_train": int(len(train["y"])), "n_test": int(len(test["y"])),
               "scene_dependent_share": float((test["reference"] != test["y"]).mean()),
               "majority_accuracy": float(max(test["y"].mean(), 1 - test["y"].mean())),
               "trees": {"iterations": best, "val_log_loss": best_loss, "seconds": seconds, **summary(p_trees, test)}}
        p_model = run_model_p(manifest)
        if p_model is not None and len(p_model) == len(test["y"]):
            row["run_model"] = summary(p_model, test)
        results.append(row)
        fmt = lambda v: "n/a" if v is None else f"{100 * v:.1f}"  # noqa: E731
        print(f"{run_dir}: {row['n_train']} training / {row['n_test']} test proposals, "
              f"{100 * row['scene_dependent_share']:.1f}% scene-dependent, majority {fmt(row['majority_accuracy'])}")
        for name in ("trees", "run_model"):
            if name in row:
                s = row[name]
                print(f"  {name:9s} acc {fmt(s['accuracy'])} AUROC {fmt(s['auroc'])} safety {fmt(s['safety'])} recall {fmt(s['recall'])} | "
                      f"scene-dep {fmt(s['scene_dependent_accuracy'])} rest {fmt(s['scene_independent_accuracy'])} "
                      f"blocked? {fmt(s['blocked_balanced'])} | by reason "
                      + " ".join(f"{k} {fmt(v)}" for k, v in s["by_reason"].items()))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
