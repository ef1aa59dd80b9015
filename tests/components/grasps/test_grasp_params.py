"""GraspParams: defaults, from_dict validation, candidate set; the hand's probe segments."""
from __future__ import annotations

import math

import numpy as np
import pytest

from components.grasps import GraspParams
from components.grasps.hand import box_probe_segments, hand_boxes, hand_probe_segments


def test_defaults_describe_the_panda_hand():
    p = GraspParams()
    assert p.opening == 0.08 and p.n_theta == 8 and p.max_proposals is None
    assert math.isclose(p.friction_half_angle, math.atan(0.5))
    assert p.fingertip - p.pad_depth <= 0.0 <= p.fingertip  # the TCP is within the pads
    assert all(s <= 0 for s in p.sigmas) and max(abs(s) for s in p.sigmas) < p.palm_offset
    np.testing.assert_allclose(p.thetas(), np.arange(8) * np.pi / 8)
    assert (p.thetas() < np.pi).all()
    np.testing.assert_allclose(GraspParams(full_turn=True, n_theta=4).thetas(), np.arange(4) * np.pi / 2)


def test_from_dict_round_trip():
    d = {"opening": 0.07, "n_theta": 4, "sigmas": [-0.01, -0.02], "friction_coefficient": 0.4,
         "max_proposals": 100, "collide_with": "scene", "full_turn": True}
    p = GraspParams.from_dict(d)
    assert p.opening == 0.07 and p.n_theta == 4 and p.sigmas == (-0.01, -0.02) and p.max_proposals == 100
    assert GraspParams.from_dict(p.to_dict()) == p
    assert GraspParams.from_dict({}) == GraspParams() == GraspParams.from_dict(None)
    assert GraspParams.from_dict({"max_proposals": None}).max_proposals is None
    assert GraspParams.from_dict({"n_theta": 6.0}).n_theta == 6  # YAML may write integers as floats


def test_from_dict_accepts_omegaconf():
    omegaconf = pytest.importorskip("omegaconf")
    cfg = omegaconf.OmegaConf.create({"sigmas": [-0.01, -0.03], "opening": 0.06})
    p = GraspParams.from_dict(cfg)
    assert p.sigmas == (-0.01, -0.03) and p.opening == 0.06


@pytest.mark.parametrize("d, fragment", [
    ({"openning": 0.08}, "openning"),
    ({"n_theta": 0}, "n_theta"),
    ({"n_theta": 2.5}, "n_theta"),
    ({"n_theta": True}, "n_theta"),
    ({"opening": -0.01}, "opening"),
    ({"opening": "wide"}, "opening"),
    ({"opening": float("nan")}, "opening"),
    ({"sigmas": []}, "sigmas"),
    ({"sigmas": "-0.01"}, "sigmas"),
    ({"sigmas": [-0.01, -0.01]}, "sigmas"),
    ({"friction_coefficient": 0.0}, "friction_coefficient"),
    ({"max_proposals": -1}, "max_proposals"),
    ({"max_proposals": 1.5}, "max_proposals"),
    ({"collide_with": "table"}, "collide_with"),
    ({"full_turn": 1}, "full_turn"),
    ({"palm_offset": 0.08}, "palm_offset"),  # the TCP would lie behind the pads
    ({"min_grasp_width": 0.09}, "min_grasp_width"),
    ({"palm_width": 0.05}, "palm_width"),
])
def test_from_dict_rejects(d, fragment):
    with pytest.raises(ValueError, match=fragment):
        GraspParams.from_dict(d)


def test_probe_segments_span_each_box():
    lo, hi = np.array([0.0, 0.0, 0.0]), np.array([0.02, 0.2, 0.06])
    starts, ends = box_probe_segments(lo, hi, spacing=0.02)
    # Every segment lies in the box and runs along exactly one axis across its full extent.
    assert ((starts >= lo - 1e-12) & (starts <= hi + 1e-12)).all() and ((ends >= lo - 1e-12) & (ends <= hi + 1e-12)).all()
    delta = ends - starts
    moving = np.abs(delta) > 0
    assert (moving.sum(axis=1) == 1).all()
    np.testing.assert_allclose(np.abs(delta).max(axis=1), (hi - lo)[moving.argmax(axis=1)])
    # Grid 2 x 11 x 4 lines per axis: 11*4 along x, 2*4 along y, 2*11 along z.
    assert len(starts) == 44 + 8 + 22
    boxes = hand_boxes(GraspParams())
    assert set(boxes) == {"finger_plus", "finger_minus", "palm"}
    assert boxes["finger_plus"][0][1] == pytest.approx(0.04) and boxes["palm"][1][2] == pytest.approx(-0.045)
    all_starts, _ = hand_probe_segments(GraspParams())
    assert len(all_starts) == 20 + 20 + 104
