"""Planner settings (the `planner` config group), apart from the planners so that the config schema imports no torch."""
from __future__ import annotations

from dataclasses import asdict, dataclass

from components.params import params_from_dict


@dataclass(frozen=True)
class SnapParams:
    max_joint_step: float = 0.05  # radians between consecutive waypoints, per joint
    chunk_waypoints: int = 65536  # waypoints expanded at once (bounds memory)
    # "reachable" proven between the waypoints too (components/collision/continuous.py); a path that cannot be
    # proven within continuous_max_depth bisections of a waypoint step is labelled a path collision
    continuous: bool = True
    continuous_sphere_depth: int = 0
    continuous_max_depth: int = 8

    @classmethod
    def from_dict(cls, values: dict | None) -> "SnapParams":
        params = params_from_dict(cls, values, "planner", ignore=())
        if not params.max_joint_step > 0 or params.chunk_waypoints < 1:
            raise ValueError(f"snap params: max_joint_step must be > 0 and chunk_waypoints >= 1, got {params}")
        if not 0 <= params.continuous_sphere_depth <= params.continuous_max_depth:
            raise ValueError(f"snap params: need 0 <= continuous_sphere_depth <= continuous_max_depth, got {params}")
        return params

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class DepthSnapParams:
    max_joint_step: float = 0.05
    thickness: float = 0.03  # metres of occupied space behind each visible surface
    voxel: float = 0.005
    pad: float = 0.1
    chunk_waypoints: int = 65536

    @classmethod
    def from_dict(cls, values: dict | None) -> "DepthSnapParams":
        params = params_from_dict(cls, values, "planner")
        if min(params.max_joint_step, params.voxel, params.chunk_waypoints) <= 0 or params.thickness < 0 or params.pad < 0:
            raise ValueError(f"depth_snap params must be positive: {params}")
        return params

    def to_dict(self) -> dict:
        return asdict(self)
