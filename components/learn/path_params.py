"""The path channels' settings (model.path_*), apart from their computation so that the config checks import no
torch."""
from __future__ import annotations

from dataclasses import dataclass

FOOTPRINT_MODES = ("none", "all", "arm")


@dataclass(frozen=True)
class PathChannelParams:
    samples: int = 8  # configurations along the path (start excluded, goal included)
    segments: int = 4  # path parts with their own channels (samples must be a multiple)
    clip: float = 0.2  # metres: gaps beyond +-clip are clipped
    shell_depth: float = 0.05  # metres behind a visible surface counted as its solid shell
    footprint: str = "none"  # none | all | arm: which spheres read the nearest surface over their image footprint
    clearance: bool = False  # a third group: each quarter's smallest 3D clearance from the visible surfaces' voxels
    clearance_voxel: float = 0.01  # metres
    clearance_thickness: float = 0.03  # metres of occupied space behind each visible surface
    # holes (pixels without a return enclosed by returns within hole_window pixels, such as a structured-light
    # sensor's invalidated object edges) read as the nearest return within that window before any channel is
    # computed; 0: off (a missing return is free space)
    hole_window: int = 0
    # a fourth group: per quarter, where in the image the arm's and the hand's sphere nearest the visible surfaces
    # lie ((u + 0.5) / W, (v + 0.5) / H of the projected centre, clamped into the image): 4 x segments channels,
    # for a network that reads its own features there (model.path_points)
    points: bool = False
    # metres the gripper links' spheres may reach outside their hulls; 0: the collision checker's own fit for every
    # link (collision=fast's 2 cm). A tighter fit of the hand, which makes most of the path's contacts, reads the
    # clearance nearer the true surfaces (session 30's probe: +0.3-0.9 scene-dependent on varied_tabletop)
    hand_protrusion: float = 0.0

    def __post_init__(self):
        if self.samples < 1 or self.segments < 1 or self.samples % self.segments:
            raise ValueError(f"path channels: samples ({self.samples}) must be a positive multiple of segments "
                             f"({self.segments})")
        if self.clip <= 0 or self.shell_depth <= 0:
            raise ValueError(f"path channels: clip and shell_depth must be positive, got {self.clip}, {self.shell_depth}")
        if self.clearance_voxel <= 0 or self.clearance_thickness < 0:
            raise ValueError(f"path channels: clearance_voxel must be positive and clearance_thickness >= 0, got "
                             f"{self.clearance_voxel}, {self.clearance_thickness}")
        if isinstance(self.hole_window, bool) or int(self.hole_window) != self.hole_window or self.hole_window < 0 \
                or (self.hole_window and self.hole_window % 2 == 0):
            raise ValueError(f"path channels: hole_window must be 0 (off) or an odd number of pixels, got {self.hole_window!r}")
        if not isinstance(self.points, bool):
            raise ValueError(f"path channels: points must be true or false, got {self.points!r}")
        if isinstance(self.hand_protrusion, bool) or not isinstance(self.hand_protrusion, (int, float)) \
                or not 0 <= self.hand_protrusion <= 0.05:
            raise ValueError(f"path channels: hand_protrusion must be 0 (off) or metres in (0, 0.05], got "
                             f"{self.hand_protrusion!r}")
        if self.footprint not in FOOTPRINT_MODES:
            raise ValueError(f"path channels: footprint must be one of {', '.join(FOOTPRINT_MODES)}, got {self.footprint!r}")

    def hand_fit(self):
        """The FastParams of the gripper links' own sphere fit (DepthRobot's hand_params), None at 0."""
        if not self.hand_protrusion:
            return None
        from components.collision.fast_params import FastParams

        return FastParams.fit_to(self.hand_protrusion)

    @property
    def n_points(self) -> int:
        """The image points of the fourth group (2 a quarter: the arm's and the hand's nearest sphere), 0 without."""
        return 2 * self.segments if self.points else 0

    @property
    def n_channels(self) -> int:
        return (3 if self.clearance else 2) * self.segments + 2 * self.n_points
