import numpy as np
import pytest

from components.evaluate.ranking import accuracy_threshold, auroc, average_precision, calibrate_threshold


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


def test_calibration_needs_enough_predicted_positives_and_a_confident_safety():
    # the top 3 are reachable, then 1 of 20 wrong: precision 1.0 on 3 says little
    rng = np.random.default_rng(0)
    p = np.linspace(1.0, 0.0, 200)
    y = np.r_[np.ones(3, bool), rng.uniform(size=197) < np.linspace(0.97, 0.0, 197)]
    plain = calibrate_threshold(p, y, np.ones(200, bool), target_safety=0.95)
    strict = calibrate_threshold(p, y, np.ones(200, bool), target_safety=0.95, min_predicted=20, confidence_z=1.645)
    if strict.threshold is not None:
        assert strict.threshold >= plain.threshold  # never looser than the plain rule
        n_predicted = int((p >= strict.threshold).sum())
        assert n_predicted >= 20
        from components.evaluate.ranking import wilson_lower_bound

        assert wilson_lower_bound(y[p >= strict.threshold].sum(), n_predicted, 1.645) >= 0.95
    # a single wrong top-scored proposal must not veto every threshold once min_predicted is set
    p2 = np.linspace(1.0, 0.0, 100)
    y2 = np.r_[False, np.ones(60, bool), np.zeros(39, bool)]
    assert calibrate_threshold(p2, y2, np.ones(100, bool), target_safety=0.95).threshold is None
    vetoed_not = calibrate_threshold(p2, y2, np.ones(100, bool), target_safety=0.95, min_predicted=30)
    assert vetoed_not.threshold is not None and vetoed_not.validation_safety >= 0.95


def test_wilson_lower_bound_hand_values():
    from components.evaluate.ranking import wilson_lower_bound

    # 95 of 100: 0.8882 at z = 1.96 (the textbook two-sided 95% Wilson interval), 0.9008 at z = 1.645
    assert abs(float(wilson_lower_bound(95, 100, 1.96)) - 0.8882) < 1e-3
    assert abs(float(wilson_lower_bound(95, 100, 1.645)) - 0.9008) < 1e-3
    assert float(wilson_lower_bound(1000, 1000, 1.645)) > 0.997


def test_accuracy_threshold_is_the_best_operating_point_of_a_brute_force_search():
    rng = np.random.default_rng(3)
    p = np.round(rng.random((4, 50)), 2)  # ties on purpose
    y = (rng.random((4, 50)) < p * 0.8).astype(np.uint8)
    mask = rng.random((4, 50)) < 0.7
    chosen = accuracy_threshold(p, y, mask)
    scores, labels = p[mask], y[mask].astype(bool)
    grid = np.r_[np.unique(scores), 1.01]
    best = max(((scores >= t) == labels).mean() for t in grid)
    assert chosen.validation_accuracy == pytest.approx(best)
    assert ((scores >= chosen.threshold) == labels).mean() == pytest.approx(best)


def test_accuracy_threshold_hand_cases():
    mask = np.ones((1, 4), dtype=bool)
    # separable at any threshold in (0.2, 0.6]: the candidate nearest 0.5 is the score 0.6
    assert accuracy_threshold(np.array([[0.1, 0.2, 0.6, 0.9]]), np.array([[0, 0, 1, 1]]), mask).threshold == 0.6
    # nothing reachable: "predict none" is the best operating point, above the top score
    none = accuracy_threshold(np.array([[0.1, 0.2, 0.6, 0.9]]), np.zeros((1, 4), np.uint8), mask)
    assert none.threshold > 0.9 and none.validation_accuracy == 1.0
    assert accuracy_threshold(np.zeros((1, 4)), np.zeros((1, 4)), np.zeros((1, 4), bool)).threshold is None
