"""Threshold-free metrics and safety calibration on proposal pixels (numpy only)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def _scores(p: np.ndarray, y: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mask = np.asarray(mask, bool)
    return np.asarray(p, np.float64)[mask], np.asarray(y)[mask].astype(bool)


def _operating_points(scores: np.ndarray, labels: np.ndarray):
    """Scores sorted high to low (labels with them), the last index of each distinct score, and the true
    positives when predicting reachable at p >= that score: one operating point per distinct score."""
    order = np.argsort(-scores, kind="mergesort")
    scores, labels = scores[order], labels[order]
    distinct = np.r_[np.flatnonzero(np.diff(scores)), len(scores) - 1]
    return scores, labels, distinct, np.cumsum(labels)[distinct]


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
    scores, labels, distinct, tp = _operating_points(scores, labels)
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


def wilson_lower_bound(successes: np.ndarray, n: np.ndarray, z: float) -> np.ndarray:
    """One-sided Wilson score lower bound of a binomial proportion (successes of n, z standard deviations)."""
    successes, n = np.asarray(successes, dtype=np.float64), np.asarray(n, dtype=np.float64)
    phat = successes / np.maximum(n, 1)
    centre = phat + z * z / (2 * n)
    spread = z * np.sqrt(phat * (1 - phat) / n + z * z / (4 * n * n))
    return (centre - spread) / (1 + z * z / n)


def calibrate_threshold(p, y, mask, target_safety: float = 0.95, min_predicted: int = 1,
                        confidence_z: float = 0.0) -> SafetyCalibration:
    """The lowest threshold whose precision on (p, y) reaches target_safety (most recall at that safety).

    Precision as a function of the threshold is not monotone; we take the lowest threshold t such that
    precision at t and at every higher distinct score stays >= target, so a slightly stricter threshold
    at deployment cannot drop below the target on this set. `min_predicted`: a threshold must predict at
    least this many proposals reachable (a precision of 3 of 3 says little). `confidence_z` > 0 asks the
    Wilson lower bound of the precision (z standard deviations, 1.645 = one-sided 95%) to reach the target
    instead of the precision itself, so that the threshold holds beyond the validation set's luck."""
    scores, labels = _scores(p, y, mask)
    n_pos = int(labels.sum())
    if len(scores) == 0 or n_pos == 0:
        return SafetyCalibration(target_safety, None, None, None)
    scores, labels, distinct, tp = _operating_points(scores, labels)
    tp = tp.astype(np.float64)
    predicted = distinct + 1.0
    precision = tp / predicted
    # The worst precision among the thresholds at or above distinct score i that predict enough proposals
    # (the few top-scored ones alone say too little to veto every threshold below them).
    enough = predicted >= min_predicted
    suffix_ok = np.minimum.accumulate(np.where(enough, precision, np.inf)) >= target_safety
    ok = suffix_ok & enough
    if confidence_z > 0:  # and at the chosen threshold itself, the confidence bound too
        ok &= wilson_lower_bound(tp, predicted, confidence_z) >= target_safety
    if not ok.any():
        return SafetyCalibration(target_safety, None, None, None)
    i = int(np.flatnonzero(ok)[-1])
    return SafetyCalibration(target_safety, float(scores[distinct[i]]), float(precision[i]), float(tp[i] / n_pos))


@dataclass
class AccuracyThreshold:
    threshold: float | None  # None: no proposals to choose on
    validation_accuracy: float | None


def accuracy_threshold(p, y, mask) -> AccuracyThreshold:
    """The threshold with the highest accuracy on (p, y): an operating point chosen on held-out scenes.

    Why: the focal loss (alpha 0.25 on the positives) biases every model towards "unreachable", by a different
    amount per model, so accuracy at p = 0.5 compares operating points as much as models. Candidates are the
    distinct scores (predict reachable at p >= t) and "nothing reachable" (just above the top score); among
    equally accurate ones the threshold nearest 0.5 is taken, so that a flat stretch does not move it."""
    scores, labels = _scores(p, y, mask)
    if len(scores) == 0:
        return AccuracyThreshold(None, None)
    scores, labels, distinct, tp = _operating_points(scores, labels)
    fp = (distinct + 1) - tp
    n_pos = int(labels.sum())
    correct = tp + (len(scores) - n_pos - fp)  # predicted reachable and right + predicted unreachable and right
    candidates = np.r_[np.nextafter(scores[0], np.inf), scores[distinct]]
    correct = np.r_[len(scores) - n_pos, correct]
    best = np.flatnonzero(correct == correct.max())
    i = int(best[np.argmin(np.abs(candidates[best] - 0.5))])
    return AccuracyThreshold(float(candidates[i]), float(correct[i] / len(scores)))
