"""Test accuracy per object, and models scored on another run's test scenes (issue 10: where the spread lies).

    python benchmarks/per_object.py RUN [RUN ...]                  # per test object, one column per run
    python benchmarks/per_object.py RUN [RUN ...] --scenes-of DATA_RUN

    python benchmarks/per_object.py RUN --split train --max-scenes 100  # on seen objects: fit or generalisation?

Each run's trained model predicts the scenes (their encode artifacts, as evaluate reads them, at p >= 0.5) of
the first run, or of DATA_RUN with --scenes-of; the labels are plan_check's. With --scenes-of every run is
scored on the proposals of the objects that none of the runs' training or validation scenes hold: models
trained on different corpora compared on the same unseen objects. Nothing is written."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _tasks(run: str) -> list[dict]:
    return json.loads((Path(run) / "manifest.json").read_text())["tasks"]


def _role(task: dict) -> str | None:
    """train, val or test: validation scenes are in the train split (their own objects) with role val."""
    return task.get("role", task.get("split"))


def _open(path: str):
    import zarr

    return zarr.open_group(path, mode="r")


def split_proposals(run: str, split: str = "test", max_scenes: int | None = None) -> dict[str, np.ndarray]:
    """Per proposal of `run`'s `split` scenes (the first max_scenes of them), scene by scene in grasps order
    (the order of encode's mask pixels): scene, object id, reachable and reason (plan_check's labels)."""
    tasks = [t for t in _tasks(run) if _role(t) == split]
    scenes = sorted({t["scene"] for t in tasks if t["stage"] == "encode"})[:max_scenes]
    out = {"scene": [], "object": [], "reachable": [], "reason": []}
    for scene in scenes:
        by_stage = {t["stage"]: t for t in tasks if t.get("scene") == scene}
        index = np.asarray(_open(by_stage["grasps"]["path"])["object_index"][:])
        ids = [o["id"] for o in _open(by_stage["scene"]["path"]).attrs["objects"]]
        labels = _open(by_stage["plan_check"]["path"])
        out["reachable"].append(np.asarray(labels["reachable"][:]))
        out["reason"].append(np.asarray(labels["reason"][:]))
        out["scene"].append(np.full(index.size, scene))
        out["object"].append(np.asarray([ids[i] for i in index]))
    return {k: np.concatenate(v) for k, v in out.items()}


def seen_objects(run: str) -> set[str]:
    """Object ids of `run`'s training and validation scenes (what its model has seen or was chosen on)."""
    return {o["id"] for t in _tasks(run) if t["stage"] == "scene" and _role(t) in ("train", "val")
            for o in _open(t["path"]).attrs["objects"]}


def predict_on(model_run: str, data_run: str, split: str = "test", max_scenes: int | None = None) -> np.ndarray:
    """`model_run`'s trained model on `data_run`'s `split` scenes: p per proposal, in split_proposals' order."""
    from components.learn.encode import blank_depth_channel
    from components.learn.predictor import ReachabilityPredictor
    from components.learn.train import predict_proba

    train = next(t for t in _tasks(model_run) if t["stage"] == "train")
    predictor = ReachabilityPredictor.from_checkpoint(train["path"])
    encoded = [_open(path) for _, path in sorted((t["scene"], t["path"]) for t in _tasks(data_run)
                                                   if t["stage"] == "encode" and _role(t) == split)[:max_scenes]]
    x = np.stack([np.asarray(e["x"][:]) for e in encoded])
    mask = np.stack([np.asarray(e["mask"][:]) for e in encoded])
    if predictor.blank_depth:  # as evaluate scores a blanked model
        blank_depth_channel(x)
    p = predict_proba(predictor.model, None, x)
    return np.concatenate([p[i][mask[i]] for i in range(len(encoded))])  # raster order = grasps order


def _accuracy(p: np.ndarray, reachable: np.ndarray) -> float:
    return float(((p >= 0.5) == reachable).mean() * 100) if reachable.size else float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+")
    parser.add_argument("--scenes-of", help="score every run's model on this run's scenes, on objects no run has seen")
    parser.add_argument("--split", default="test", choices=("train", "val", "test"))
    parser.add_argument("--max-scenes", type=int, default=None, help="the first N scenes of the split")
    args = parser.parse_args()
    from components.evaluate.ranking import auroc

    data_run = args.scenes_of or args.runs[0]
    data = split_proposals(data_run, args.split, args.max_scenes)
    unseen = np.ones(data["object"].size, bool)
    if args.scenes_of:  # only objects that no run's model has seen
        unseen = ~np.isin(data["object"], sorted(set().union(*(seen_objects(r) for r in args.runs))))
    p = {r: predict_on(r, data_run, args.split, args.max_scenes) for r in args.runs}
    print(f"{data_run}, {args.split} scenes: {data['object'].size} proposals, {int(unseen.sum())} of them scored "
          f"({len(set(data['object'][unseen]))} objects)")
    print("| object | proposals | reachable % | " + " | ".join(Path(r).name for r in args.runs) + " |")
    print("|---|---:|---:|" + "---:|" * len(args.runs))
    for obj in sorted(set(data["object"][unseen])):
        sel = unseen & (data["object"] == obj)
        print(f"| {obj} | {int(sel.sum())} | {100 * data['reachable'][sel].mean():.0f} | "
              + " | ".join(f"{_accuracy(p[r][sel], data['reachable'][sel]):.1f}" for r in args.runs) + " |")
    classes = sorted({o.rsplit("_", 1)[0] for o in data["object"][unseen]})
    for cls in classes + ["all"]:
        sel = unseen & (np.char.startswith(data["object"].astype(str), cls + "_") if cls != "all" else True)
        y = data["reachable"][sel]
        cells = []
        for r in args.runs:
            score = auroc(p[r][sel].astype(np.float32), y.astype(np.uint8), np.ones(y.shape, bool))
            cells.append(f"{_accuracy(p[r][sel], y):.1f} (AUROC {'n/a' if score is None else f'{100 * score:.1f}'})")
        print(f"| **{cls}** | {int(sel.sum())} | {100 * y.mean():.0f} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
