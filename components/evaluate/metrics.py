"""Binary reachability metrics over grasp-proposal pixels.

A proposal is predicted reachable iff p >= threshold (0.5 by default: "p rounded"). Only pixels where
mask is True are proposals; every other pixel is ignored.

"Safety" is the precision of the "reachable" prediction, tp / (tp + fp): the share of grasps the network
would send to the planner that really are reachable. Ratios whose denominator is zero (safety with no
positive prediction, recall with no reachable proposal, anything with no proposals) are float('nan');
`to_dict()` writes those as None so the result is valid JSON.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np


def _ratio(num: int, den: int) -> float:
    return num / den if den > 0 else float("nan")


@dataclass(frozen=True)
class ReachabilityMetrics:
    accuracy: float  # (tp + tn) / n_proposals
    safety: float  # tp / (tp + fp), precision of "reachable"; nan when nothing is predicted reachable
    recall: float  # tp / (tp + fn); nan when no proposal is truly reachable
    tp: int
    fp: int
    tn: int
    fn: int
    n_proposals: int
    positive_rate: float  # (tp + fn) / n_proposals, share of proposals that are truly reachable

    @classmethod
    def from_counts(cls, tp: int, fp: int, tn: int, fn: int) -> "ReachabilityMetrics":
        """Build from confusion counts (e.g. summed over batches)."""
        tp, fp, tn, fn = (int(c) for c in (tp, fp, tn, fn))
        if min(tp, fp, tn, fn) < 0:
            raise ValueError(f"confusion counts must be >= 0, got tp={tp} fp={fp} tn={tn} fn={fn}")
        n = tp + fp + tn + fn
        return cls(accuracy=_ratio(tp + tn, n), safety=_ratio(tp, tp + fp), recall=_ratio(tp, tp + fn),
                   tp=tp, fp=fp, tn=tn, fn=fn, n_proposals=n, positive_rate=_ratio(tp + fn, n))

    def to_dict(self) -> dict:
        """JSON-safe: ints stay ints, floats are Python floats, NaN becomes None."""
        out = {}
        for key, value in asdict(self).items():
            if isinstance(value, float):
                out[key] = None if math.isnan(value) else float(value)
            else:
                out[key] = int(value)
        return out


def confusion_counts(p, y, mask, threshold: float = 0.5) -> tuple[int, int, int, int]:
    """(tp, fp, tn, fn) over mask pixels; p probabilities, y labels in {0, 1}, all the same shape."""
    p, y, mask = np.asarray(p), np.asarray(y), np.asarray(mask)
    if not (p.shape == y.shape == mask.shape):
        raise ValueError(f"p, y and mask must have the same shape, got {p.shape}, {y.shape}, {mask.shape}")
    if mask.dtype != np.bool_:
        raise ValueError(f"mask must be boolean, got dtype {mask.dtype}")
    p_sel = p[mask]
    y_sel = y[mask]
    if p_sel.size and not np.all(np.isfinite(p_sel)):
        raise ValueError("p contains NaN or inf at proposal pixels")
    if y_sel.size and not np.all((y_sel == 0) | (y_sel == 1)):
        raise ValueError("y must be 0 or 1 at proposal pixels")
    predicted = p_sel >= threshold
    actual = y_sel.astype(bool)
    tp = int(np.count_nonzero(predicted & actual))
    fp = int(np.count_nonzero(predicted & ~actual))
    tn = int(np.count_nonzero(~predicted & ~actual))
    fn = int(np.count_nonzero(~predicted & actual))
    return tp, fp, tn, fn


def binary_metrics(p, y, mask, threshold: float = 0.5) -> ReachabilityMetrics:
    """Metrics of the thresholded prediction (reachable iff p >= threshold) on the mask-True pixels."""
    return ReachabilityMetrics.from_counts(*confusion_counts(p, y, mask, threshold))
