import numpy as np
import pytest

from components.evaluate.breakdown import proposal_breakdown


def test_breakdown_by_reason_and_scene_dependent_subset():
    p = np.array([0.9, 0.2, 0.8, 0.1, 0.6, 0.3])
    reachable = np.array([1, 0, 0, 0, 1, 1], bool)
    reason = np.array([0, 1, 3, 2, 0, 0], np.uint8)
    reference = np.array([1, 0, 1, 0, 1, 0], bool)  # proposals 2 and 5 are scene-dependent
    out = proposal_breakdown(p, reachable, reason, reference)
    assert out["by_reason"]["reachable"] == {"n": 3, "accuracy": pytest.approx(2 / 3)}
    assert out["by_reason"]["path"] == {"n": 1, "accuracy": 0.0}  # predicted reachable, path in collision
    dep = out["scene_dependent"]
    assert dep["n_proposals"] == 2 and dep["share"] == pytest.approx(2 / 6)
    assert dep["accuracy"] == 0.0  # 0.8 on an unreachable one, 0.3 on a reachable one
    assert out["scene_independent"]["accuracy"] == 1.0
    # the oracle predicts the reference label: wrong exactly on the scene-dependent proposals
    assert out["oracle"]["accuracy"] == pytest.approx(4 / 6)


def test_breakdown_without_reference_and_bad_shapes():
    out = proposal_breakdown(np.array([0.7]), np.array([True]), np.array([0]), None)
    assert "scene_dependent" not in out and out["by_reason"]["no_ik"] == {"n": 0, "accuracy": None}
    with pytest.raises(ValueError, match="vectors"):
        proposal_breakdown(np.zeros(3), np.zeros(2, bool), np.zeros(3), None)
