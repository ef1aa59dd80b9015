"""Threshold-free metrics and safety calibration on proposal pixels (numpy only)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def _scores(p: np.ndarray, y: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mask = np.asarray(mask, bool)
    return np.asarray(p, np.float64)[mask], np.asarray(y)[mask].astype(bool)


def auroc(p, y, mask) -> float | None:
    """Area under the ROC curve (Mann-Whitney U with average ranks for ties); None with one class only."""
    scores, labels = _scores(p, y, mask)
    n_pos, n_neg = int(labels.sum()), int((~labels).sum())
    if n_pos == 0 or n_neg == 0:
        return None
    order = np.argsort(scores, kind="mergesort")
    sorted_scores = scores[order]
    ranks = np.empty(len(scores))
    # Average ranks over ties so that equal scores count half.
    _, first, counts = np.unique(sorted_scores, return_index=True, return_counts=True)
    average = first + (counts + 1) / 2.0
    ranks[order] = np.repeat(average, counts)
    return float((ranks[labels].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


def average_precision(p, y, mask) -> float | None:
    """Step-wise area under precision-recall (sklearn's definition); None without positives."""
    scores, labels = _scores(p, y, mask)
    n_pos = int(labels.sum())
    if n_pos == 0:
        return None
    order = np.argsort(-scores, kind="mergesort")
    scores, labels = scores[order], labels[order]
    # One operating point per distinct score.
    distinct = np.r_[np.flatnonzero(np.diff(scores)), len(scores) - 1]
    tp = np.cumsum(labels)[distinct]
    fp = (distinct + 1) - tp
    precision = tp / (tp + fp)
    recall = tp / n_pos
    return float(np.sum(np.diff(np.r_[0.0, recall]) * precision))


@dataclass
class SafetyCalibration:
    target_safety: float
    threshold: float | None  # None: no threshold reaches the target on the validation set
    validation_safety: float | None
    validation_recall: float | None


def calibrate_threshold(p, y, mask, target_safety: float = 0.95, min_predicted: int = 1) -> SafetyCalibration:
    """The lowest threshold whose precision on (p, y) reaches target_safety (most recall at that safety).

    Precision as a function of the threshold is not monotone; we take the lowest threshold t such that
    precision at t and at every higher distinct score stays >= target, so a slightly stricter threshold
    at deployment cannot drop below the target on this set."""
    scores, labels = _scores(p, y, mask)
    n_pos = int(labels.sum())
    if len(scores) == 0 or n_pos == 0:
        return SafetyCalibration(target_safety, None, None, None)
    order = np.argsort(-scores, kind="mergesort")
    scores, labels = scores[order], labels[order]
    distinct = np.r_[np.flatnonzero(np.diff(scores)), len(scores) - 1]
    tp = np.cumsum(labels)[distinct].astype(np.float64)
    predicted = distinct + 1.0
    precision = tp / predicted
    # suffix_min[i]: the worst precision among thresholds at or above distinct score i.
    suffix_ok = np.minimum.accumulate(precision) >= target_safety
    ok = suffix_ok & (predicted >= min_predicted)
    if not ok.any():
        return SafetyCalibration(target_safety, None, None, None)
    i = int(np.flatnonzero(ok)[-1])
    return SafetyCalibration(target_safety, float(scores[distinct[i]]), float(precision[i]), float(tp[i] / n_pos))
