import numpy as np
import pytest

from components.evaluate.paired import BOOTSTRAP_DRAWS, BOOTSTRAP_SEED, paired_lead


def _models(rng, n_scenes, per_scene, acc_a, acc_b):
    scene = np.repeat(np.arange(n_scenes), per_scene)
    return rng.random(len(scene)) < acc_a, rng.random(len(scene)) < acc_b, scene


def test_the_lead_is_the_pooled_accuracy_difference_and_its_interval_holds_it():
    correct_a = np.array([1, 1, 1, 0, 1, 1], dtype=bool)
    correct_b = np.array([1, 0, 1, 0, 0, 1], dtype=bool)
    scene = np.array([0, 0, 1, 1, 2, 2])
    lead = paired_lead(correct_a, correct_b, scene)
    assert lead.lead == pytest.approx(100 * 2 / 6) and lead.n_proposals == 6 and lead.n_scenes == 3
    assert lead.low <= lead.lead <= lead.high
    # a never worse than b in any scene: no resample can put b ahead
    assert lead.low >= 0
    # the same inputs give the same interval (a fixed seed)
    assert paired_lead(correct_a, correct_b, scene) == lead


def test_a_clear_lead_excludes_zero_and_equal_models_do_not():
    rng = np.random.default_rng(1)
    a, b, scene = _models(rng, 100, 50, 0.95, 0.90)
    clear = paired_lead(a, b, scene)
    assert clear.sign == 1 and 3 < clear.lead < 7
    a, b, scene = _models(rng, 100, 50, 0.93, 0.93)
    level = paired_lead(a, b, scene)
    assert level.sign == 0 and level.low < 0 < level.high
    assert paired_lead(b, a, scene).lead == pytest.approx(-level.lead)


def test_scenes_that_move_together_widen_the_interval():
    """Two models that differ by whole scenes (a right on all of some scenes where b is wrong on all): the
    proposals of a scene are not independent, and the scene bootstrap's interval is wider than one that
    treated every proposal as its own scene."""
    rng = np.random.default_rng(2)
    n_scenes, per = 40, 100
    scene = np.repeat(np.arange(n_scenes), per)
    better = rng.random(n_scenes) < 0.5
    correct_a = np.repeat(better, per)
    correct_b = np.repeat(~better, per)
    by_scene = paired_lead(correct_a, correct_b, scene)
    by_proposal = paired_lead(correct_a, correct_b, np.arange(len(scene)))
    assert by_scene.lead == pytest.approx(by_proposal.lead)
    assert (by_scene.high - by_scene.low) > 5 * (by_proposal.high - by_proposal.low)


def test_a_subset_is_compared_alone_and_an_empty_one_gives_none():
    correct_a = np.array([1, 0, 1, 1], dtype=bool)
    correct_b = np.array([0, 0, 1, 0], dtype=bool)
    scene = np.array([0, 0, 1, 1])
    subset = np.array([True, False, False, True])
    lead = paired_lead(correct_a, correct_b, scene, subset)
    assert lead.lead == pytest.approx(100.0) and lead.n_proposals == 2 and lead.n_scenes == 2
    assert paired_lead(correct_a, correct_b, scene, np.zeros(4, dtype=bool)) is None


def test_bad_shapes_and_settings_are_named():
    with pytest.raises(ValueError, match="vectors"):
        paired_lead(np.ones(3, bool), np.ones(4, bool), np.zeros(3))
    with pytest.raises(ValueError, match="subset"):
        paired_lead(np.ones(3, bool), np.ones(3, bool), np.zeros(3), np.ones(2, bool))
    with pytest.raises(ValueError, match="level"):
        paired_lead(np.ones(3, bool), np.ones(3, bool), np.zeros(3), level=1.5)


def test_scenes_of_unequal_size_are_pooled_as_a_plain_loop_over_the_same_draws_pools_them():
    rng = np.random.default_rng(4)
    sizes = rng.integers(1, 60, size=25)
    scene = np.repeat(np.arange(25), sizes)
    a, b = rng.random(len(scene)) < 0.9, rng.random(len(scene)) < 0.8
    lead = paired_lead(a, b, scene)
    picks = np.random.default_rng(BOOTSTRAP_SEED).integers(0, 25, size=(BOOTSTRAP_DRAWS, 25))
    loop = []
    for draw in picks:
        rows = np.concatenate([np.flatnonzero(scene == s) for s in draw])
        loop.append(100 * (a[rows].astype(int) - b[rows].astype(int)).mean())
    assert (lead.low, lead.high) == pytest.approx(tuple(np.percentile(loop, [2.5, 97.5])))


def test_a_lead_on_few_scenes_is_never_called_clear():
    scene = np.repeat(np.arange(3), 20)
    lead = paired_lead(np.ones(60, bool), np.zeros(60, bool), scene)
    assert lead.low == lead.high == 100.0 and lead.sign == 0 and lead.text().endswith("(3 scenes)")
