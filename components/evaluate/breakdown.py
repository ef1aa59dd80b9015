"""Where a reachability model is right: by label reason, and on the proposals the scene decides.

A proposal is scene-dependent when its label changes once it is relabelled with its own object alone in
the environment's nominal setting (the `reference` stage): everything else about it (pose, object, IK
solutions, planner) is the same, so only the rest of the scene (other objects, distractors, how the
environment differs from nominal) decides it. A model that never looks beyond the proposal's own values
can predict at best the reference label there, and the reference label is wrong on every such proposal
by construction: the subset is where reading the scene is the only way to be right."""
from __future__ import annotations

import numpy as np

from components.evaluate.metrics import binary_metrics

REASONS = {0: "reachable", 1: "no_ik", 2: "gripper", 3: "path"}


def _subset_metrics(p: np.ndarray, y: np.ndarray, threshold: float) -> dict:
    """accuracy / safety / recall / n of p [n] against y [n] (proposal vectors)."""
    m = binary_metrics(p[None], y[None].astype(np.uint8), np.ones((1, len(p)), dtype=bool), threshold).to_dict()
    return {k: m[k] for k in ("accuracy", "safety", "recall", "n_proposals", "positive_rate")}


def blocked_by_scene(p: np.ndarray, reachable: np.ndarray, reference: np.ndarray, threshold: float = 0.5) -> dict | None:
    """On the proposals reachable with their own object alone (reference [n] True): does the model tell those
    the rest of the scene blocks from those it leaves reachable? The scene-dependent subset is one-sided
    (the clutter only takes reachability away), so its accuracy rewards predicting "unreachable"; the
    balanced accuracy here (mean of the recall on the unblocked and the specificity on the blocked) does
    not: always "reachable" and always "unreachable" both score 50. None without both kinds."""
    predicted = np.asarray(p) >= threshold
    reachable, reference = np.asarray(reachable, dtype=bool), np.asarray(reference, dtype=bool)
    free, blocked = reference & reachable, reference & ~reachable
    if not free.any() or not blocked.any():
        return None
    recall, specificity = float(predicted[free].mean()), float((~predicted[blocked]).mean())
    return {"n_free": int(free.sum()), "n_blocked": int(blocked.sum()), "recall_free": recall,
            "specificity_blocked": specificity, "balanced_accuracy": (recall + specificity) / 2}


def proposal_breakdown(p: np.ndarray, reachable: np.ndarray, reason: np.ndarray, reference: np.ndarray | None,
                       threshold: float = 0.5) -> dict:
    """Metrics of predictions p [n] (probabilities of the n test proposals) against their labels
    reachable [n] bool, broken down by the label's reason [n] (0..3) and, given the reference labels
    reference [n] bool, on the scene-dependent subset (reference != reachable) and the rest, plus the
    scene-blind oracle (predicting the reference label) overall."""
    p = np.asarray(p, dtype=np.float64)
    y = np.asarray(reachable, dtype=bool)
    reason = np.asarray(reason)
    if not (p.shape == y.shape == reason.shape) or p.ndim != 1:
        raise ValueError(f"p, reachable and reason must be [n] vectors, got {p.shape}, {y.shape}, {reason.shape}")
    out: dict = {"by_reason": {}}
    for code, name in REASONS.items():
        rows = reason == code
        out["by_reason"][name] = {"n": int(rows.sum()),
                                  "accuracy": float(((p[rows] >= threshold) == y[rows]).mean()) if rows.any() else None}
    if reference is None:
        return out
    reference = np.asarray(reference, dtype=bool)
    if reference.shape != y.shape:
        raise ValueError(f"reference must be [n] like reachable, got {reference.shape}")
    dependent = reference != y
    out["scene_dependent"] = {**_subset_metrics(p[dependent], y[dependent], threshold),
                              "share": float(dependent.mean()) if len(y) else None}
    out["scene_independent"] = _subset_metrics(p[~dependent], y[~dependent], threshold)
    out["oracle"] = {**_subset_metrics(reference.astype(np.float64), y, 0.5),
                     "predicts": "each proposal's label with its own object alone in the nominal environment"}
    return out
