import numpy as np

from components.evaluate.ranking import auroc, average_precision, calibrate_threshold


def _brute_auroc(scores, labels):
    pos, neg = scores[labels], scores[~labels]
    wins = (pos[:, None] > neg[None, :]).sum() + 0.5 * (pos[:, None] == neg[None, :]).sum()
    return wins / (len(pos) * len(neg))


def test_auroc_matches_pairwise_definition():
    rng = np.random.default_rng(0)
    p = np.round(rng.uniform(size=300), 2)  # ties on purpose
    y = rng.uniform(size=300) < p
    mask = rng.uniform(size=300) < 0.8
    assert abs(auroc(p, y, mask) - _brute_auroc(p[mask], y[mask])) < 1e-12
    assert auroc(p, np.zeros(300, bool), mask) is None


def test_average_precision_hand_case():
    # ranked: pos, neg, pos -> precision at the positives: 1, 2/3 -> AP = (1 + 2/3) / 2
    p = np.array([0.9, 0.8, 0.7])
    y = np.array([1, 0, 1])
    assert abs(average_precision(p, y, np.ones(3, bool)) - (1 + 2 / 3) / 2) < 1e-12


def test_calibration_reaches_target_and_keeps_most_recall():
    p = np.array([0.95, 0.9, 0.85, 0.8, 0.7, 0.6, 0.5, 0.4])
    y = np.array([1, 1, 1, 1, 0, 1, 0, 0], bool)
    cal = calibrate_threshold(p, y, np.ones(8, bool), target_safety=0.95)
    assert cal.threshold == 0.8 and cal.validation_safety == 1.0 and cal.validation_recall == 0.8
    loose = calibrate_threshold(p, y, np.ones(8, bool), target_safety=0.8)
    assert loose.threshold == 0.6 and abs(loose.validation_safety - 5 / 6) < 1e-12
    assert calibrate_threshold(p, np.zeros(8, bool), np.ones(8, bool)).threshold is None
