"""How sure a lead of one model over another is: a paired scene bootstrap of their accuracy difference.

Two models scored on the same test proposals are compared proposal by proposal; the proposals of one scene
share its clutter, so they are not independent draws: the bootstrap resamples whole scenes (with
replacement) and recomputes the pooled accuracy difference each time. The percentile interval of those
differences says whether a lead of a few tenths of a point is a finding (the interval excludes 0) or
noise of which scenes were drawn. It does not cover the training's own randomness (initialisation, batch
order): the replicates measure that."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

BOOTSTRAP_DRAWS = 2000
BOOTSTRAP_SEED = 0  # fixed, so that a report of the same runs has the same bytes
MIN_SCENES = 10  # fewer scenes than this: no resampling of them says much, so the lead is never called clear


@dataclass(frozen=True)
class PairedLead:
    """Accuracy of model a minus model b on the same proposals, in points, with its interval."""

    lead: float  # pooled over the proposals
    low: float  # the interval's ends (percentiles of the scene bootstrap)
    high: float
    n_proposals: int
    n_scenes: int  # scenes with at least one of the proposals

    @property
    def sign(self) -> int:
        """+1 where the interval lies above 0, -1 where below, 0 where it holds 0 or rests on fewer than
        MIN_SCENES scenes (one scene's interval is the lead itself)."""
        if self.n_scenes < MIN_SCENES:
            return 0
        return 1 if self.low > 0 else -1 if self.high < 0 else 0

    def text(self) -> str:
        scenes = f" ({self.n_scenes} scenes)" if self.n_scenes < MIN_SCENES else ""
        return f"{self.lead:+.1f} [{self.low:+.1f}, {self.high:+.1f}]{scenes}"


def paired_lead(correct_a: np.ndarray, correct_b: np.ndarray, scene: np.ndarray, subset: np.ndarray | None = None,
                level: float = 0.95, draws: int = BOOTSTRAP_DRAWS, seed: int = BOOTSTRAP_SEED) -> PairedLead | None:
    """correct_a, correct_b [n] bool (each model right on each proposal), scene [n] int (the proposal's test
    scene), subset [n] bool (the proposals to compare; all by default) -> the lead of a over b in accuracy
    points and its `level` interval from `draws` scene resamples; None where the subset is empty."""
    correct_a, correct_b = np.asarray(correct_a, dtype=bool), np.asarray(correct_b, dtype=bool)
    scene = np.asarray(scene)
    if not (correct_a.shape == correct_b.shape == scene.shape) or correct_a.ndim != 1:
        raise ValueError(f"correct_a, correct_b and scene must be [n] vectors, got {correct_a.shape}, "
                         f"{correct_b.shape}, {scene.shape}")
    if not 0 < level < 1 or draws < 1:
        raise ValueError(f"level must be in (0, 1) and draws >= 1, got {level}, {draws}")
    rows = np.ones(len(scene), dtype=bool) if subset is None else np.asarray(subset, dtype=bool)
    if rows.shape != scene.shape:
        raise ValueError(f"subset must be [n] like scene, got {rows.shape}")
    if not rows.any():
        return None
    _, index = np.unique(scene[rows], return_inverse=True)
    diff = correct_a[rows].astype(np.int64) - correct_b[rows].astype(np.int64)
    per_scene = np.bincount(index, weights=diff)  # [S] a's extra right answers in each scene
    count = np.bincount(index).astype(np.float64)  # [S] proposals of the subset in each scene
    n_scenes = len(count)
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, n_scenes, size=(draws, n_scenes))  # [draws, S] scenes drawn with replacement
    weights = np.zeros((draws, n_scenes))
    np.add.at(weights, (np.arange(draws)[:, None], picks), 1.0)  # how often each scene was drawn
    leads = 100 * (weights @ per_scene) / (weights @ count)  # every draw holds >= 1 proposal: count > 0
    tail = 100 * (1 - level) / 2
    low, high = np.percentile(leads, [tail, 100 - tail])
    return PairedLead(lead=float(100 * diff.sum() / len(diff)), low=float(low), high=float(high),
                      n_proposals=int(len(diff)), n_scenes=int(n_scenes))
