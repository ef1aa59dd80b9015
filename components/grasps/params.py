"""Parameters of the grasp proposal sampler: the parallel-jaw hand's geometry and the candidate set.

Hand frame (the contract's TCP frame): x = c x a, y = c (closing axis), z = a (approach). Along z the
hand is laid out as: palm box [-palm_offset - palm_height, -palm_offset], fingers from the palm face
forward by finger_length, so the fingertips sit at z = finger_length - palm_offset; the finger pads are
the last pad_depth of each finger. The TCP (z = 0) must lie within the pads' span, since the contact
rays are cast along the closing line through the TCP.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field

import numpy as np

from components.params import params_from_dict

COLLIDE_WITH = ("object", "scene")


def _default_sigmas() -> list[float]:
    # From 5 mm behind the visible point down to 4 cm: deeper would put the palm face (4.5 cm behind the
    # TCP) through the surface along the normal. 0 is left out: there the closing line is tangent to the
    # surface at p, so the contacts come from grazing rays or sit on an edge with the pad half in the air.
    return [-0.005, -0.01, -0.015, -0.02, -0.025, -0.03, -0.035, -0.04]


@dataclass(frozen=True)
class GraspParams:
    # Candidates: rolls theta_k = k * pi / n_theta (k < n_theta), or k * 2 pi / n_theta with full_turn.
    # The hand is symmetric under a half turn about the approach axis, so [0, pi) already holds every
    # distinct finger placement; full_turn also samples the flipped frames (the same metric, but a
    # different wrist angle for IK).
    n_theta: int = 8
    full_turn: bool = False
    sigmas: tuple[float, ...] = field(default_factory=lambda: tuple(_default_sigmas()))  # metres along n
    # Parallel jaw.
    opening: float = 0.08  # metres between the open fingers' inner faces
    friction_coefficient: float = 0.5  # friction cone half-angle atan(mu)
    min_grasp_width: float = 0.001  # metres between the two contacts (rejects knife-edge contacts)
    # Fingers (boxes): width along x, thickness along the closing axis, length along the approach.
    finger_width: float = 0.02
    finger_thickness: float = 0.01
    finger_length: float = 0.054  # palm face to fingertip
    pad_depth: float = 0.018  # the contact pad: the fingertip's last pad_depth along the approach
    # Palm (box): width along the closing axis, depth along x, height along the approach.
    palm_width: float = 0.20
    palm_depth: float = 0.06
    palm_height: float = 0.06
    palm_offset: float = 0.045  # TCP to the palm face, along -approach
    # Open-hand collision filter: probe segments through the hand boxes at about this spacing, tested
    # against the grasped object only ("object") or every mesh of the scene, table included ("scene").
    collision_spacing: float = 0.02
    collide_with: str = field(default="object", metadata={"choices": COLLIDE_WITH})
    # Score = 1 - weighted mean of three penalties in [0, 1]: friction (the larger contact angle over
    # atan(mu)), centring (the contacts' midpoint's distance from the TCP over opening / 2) and depth (|sigma| over
    # the largest |sigma|).
    friction_weight: float = 0.6
    centring_weight: float = 0.3
    depth_weight: float = 0.1
    max_proposals: int | None = None  # None: no cap; else a seeded subset of this size

    def __post_init__(self):
        def bad(name: str, why: str):
            raise ValueError(f"grasps.{name}: {why}, got {getattr(self, name)!r}")

        object.__setattr__(self, "sigmas", tuple(float(s) for s in self.sigmas))  # lists too; hashable
        if isinstance(self.n_theta, bool) or not isinstance(self.n_theta, (int, np.integer)) or self.n_theta < 1:
            bad("n_theta", "must be an integer >= 1")
        if not isinstance(self.full_turn, (bool, np.bool_)):
            bad("full_turn", "must be a boolean")
        if len(self.sigmas) == 0:
            bad("sigmas", "must hold at least one offset")
        if len(set(self.sigmas)) != len(self.sigmas):
            bad("sigmas", "must not repeat an offset")
        for name in ("opening", "friction_coefficient", "finger_width", "finger_thickness", "finger_length",
                     "pad_depth", "palm_width", "palm_depth", "palm_height", "collision_spacing"):
            if not math.isfinite(getattr(self, name)) or getattr(self, name) <= 0:
                bad(name, "must be a positive number")
        for name in ("min_grasp_width", "palm_offset", "friction_weight", "centring_weight", "depth_weight"):
            if not math.isfinite(getattr(self, name)) or getattr(self, name) < 0:
                bad(name, "must be a non-negative number")
        if self.min_grasp_width >= self.opening:
            bad("min_grasp_width", f"must be below the opening ({self.opening})")
        if self.palm_width < self.opening + 2 * self.finger_thickness:
            bad("palm_width", "must hold both open fingers (opening + 2 * finger_thickness)")
        if self.pad_depth > self.finger_length:
            bad("pad_depth", f"must not exceed finger_length ({self.finger_length})")
        if not (self.fingertip - self.pad_depth <= 0.0 <= self.fingertip):
            bad("palm_offset", f"must put the TCP within the finger pads (fingertip at z = finger_length - "
                               f"palm_offset = {self.fingertip:.4f}, pad depth {self.pad_depth})")
        if self.collide_with not in COLLIDE_WITH:
            bad("collide_with", f"must be one of {COLLIDE_WITH}")
        if self.max_proposals is not None and (
                isinstance(self.max_proposals, bool) or not isinstance(self.max_proposals, (int, np.integer))
                or self.max_proposals < 0):
            bad("max_proposals", "must be null or an integer >= 0")

    @property
    def fingertip(self) -> float:
        """z of the fingertips in the TCP frame."""
        return self.finger_length - self.palm_offset

    @property
    def friction_half_angle(self) -> float:
        return math.atan(self.friction_coefficient)

    def thetas(self) -> np.ndarray:
        """Candidate rolls [n_theta] float64."""
        turn = 2 * np.pi if self.full_turn else np.pi
        return np.arange(self.n_theta) * (turn / self.n_theta)

    @classmethod
    def from_dict(cls, d: Mapping | None) -> "GraspParams":
        """Build from a config mapping (a Hydra subtree); unknown keys and bad values raise ValueError."""
        return params_from_dict(cls, d, "grasps", ignore=())

    def to_dict(self) -> dict:
        out = asdict(self)
        out["sigmas"] = list(self.sigmas)
        return out

