import json
import math

import numpy as np
import pytest

from components.evaluate.metrics import ReachabilityMetrics, binary_metrics, confusion_counts


def test_hand_built_counts():
    p = np.array([[0.9, 0.5, 0.49, 0.1],
                  [0.7, 0.2, 0.99, 0.0]], dtype=np.float32)
    y = np.array([[1, 0, 1, 0],
                  [0, 1, 1, 1]], dtype=np.uint8)
    mask = np.array([[True, True, True, True],
                     [True, True, False, False]])  # the last two pixels are not proposals
    m = binary_metrics(p, y, mask)
    # predicted reachable (p >= 0.5) on mask: 0.9 (y1 tp), 0.5 (y0 fp), 0.7 (y0 fp)
    # predicted unreachable: 0.49 (y1 fn), 0.1 (y0 tn), 0.2 (y1 fn)
    assert (m.tp, m.fp, m.tn, m.fn, m.n_proposals) == (1, 2, 1, 2, 6)
    assert m.accuracy == pytest.approx(2 / 6)
    assert m.safety == pytest.approx(1 / 3)
    assert m.recall == pytest.approx(1 / 3)
    assert m.positive_rate == pytest.approx(3 / 6)


def test_threshold_is_inclusive_and_configurable():
    p = np.array([0.5, 0.6])
    y = np.array([1, 1])
    mask = np.array([True, True])
    assert binary_metrics(p, y, mask).tp == 2
    assert binary_metrics(p, y, mask, threshold=0.55).tp == 1


def test_no_positive_prediction_gives_nan_safety_and_none_in_json():
    p = np.array([0.1, 0.2, 0.3])
    y = np.array([0, 1, 0])
    m = binary_metrics(p, y, np.ones(3, bool))
    assert math.isnan(m.safety) and m.recall == 0.0 and m.accuracy == pytest.approx(2 / 3)
    d = m.to_dict()
    assert d["safety"] is None and d["tp"] == 0 and isinstance(d["n_proposals"], int)
    assert json.loads(json.dumps(d, allow_nan=False)) == d


def test_empty_mask():
    m = binary_metrics(np.ones((2, 2)), np.ones((2, 2), np.uint8), np.zeros((2, 2), bool))
    assert m.n_proposals == 0
    d = m.to_dict()
    assert d["accuracy"] is None and d["safety"] is None and d["recall"] is None and d["positive_rate"] is None


def test_perfect_prediction():
    y = np.array([[1, 0], [0, 1]], np.uint8)
    m = binary_metrics(y.astype(np.float32), y, np.ones((2, 2), bool))
    assert m.to_dict() == {"accuracy": 1.0, "safety": 1.0, "recall": 1.0, "tp": 2, "fp": 0, "tn": 2, "fn": 0,
                           "n_proposals": 4, "positive_rate": 0.5}


def test_from_counts_matches_and_validates():
    rng = np.random.default_rng(0)
    p, y, mask = rng.random((3, 5, 6)), (rng.random((3, 5, 6)) < 0.3).astype(np.uint8), rng.random((3, 5, 6)) < 0.5
    assert ReachabilityMetrics.from_counts(*confusion_counts(p, y, mask)) == binary_metrics(p, y, mask)
    with pytest.raises(ValueError):
        ReachabilityMetrics.from_counts(-1, 0, 0, 0)


def test_bad_inputs_raise():
    with pytest.raises(ValueError, match="same shape"):
        binary_metrics(np.zeros(3), np.zeros(4), np.ones(3, bool))
    with pytest.raises(ValueError, match="boolean"):
        binary_metrics(np.zeros(3), np.zeros(3), np.ones(3, np.uint8))
    with pytest.raises(ValueError, match="0 or 1"):
        binary_metrics(np.zeros(3), np.full(3, 2), np.ones(3, bool))
    with pytest.raises(ValueError, match="NaN"):
        binary_metrics(np.full(3, np.nan), np.zeros(3), np.ones(3, bool))
