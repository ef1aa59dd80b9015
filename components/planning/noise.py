"""A label-noise measure in the spirit of the seed's Fig 7: how often a proposal's label disagrees
with the labels of the proposals around it.

label_noise = the share of proposals whose label differs from more than half of their k nearest
neighbouring proposals (Euclidean, on the given positions: 3D TCP positions or pixel coordinates).
Smooth label fields (reachability changes along a few boundaries) score low; salt-and-pepper labels
(a planner flipping between neighbouring, nearly identical grasps) score high.
"""
from __future__ import annotations

import numpy as np


def label_noise(positions: np.ndarray, labels: np.ndarray, k: int = 8) -> float | None:
    """positions [m, d], labels [m] (bool or int) -> share in [0, 1], or None with fewer than k + 1 proposals."""
    from scipy.spatial import cKDTree

    positions = np.asarray(positions, dtype=np.float64)
    labels = np.asarray(labels)
    keep = np.isfinite(positions).all(axis=1)
    positions, labels = positions[keep], labels[keep]
    if len(labels) <= k:
        return None
    _, neighbours = cKDTree(positions).query(positions, k=k + 1)  # the first is the point itself (or a twin)
    neighbours = neighbours[:, 1:]
    disagree = (labels[neighbours] != labels[:, None]).sum(axis=1)
    return float((disagree * 2 > k).mean())
