"""The robot's config: `RobotSpec`, the contract's scene.robot attributes, validated against its URDF."""
from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from components.robot.urdf import URDFInfo, resolve_urdf_path


def _matrix4(value, key: str) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (4, 4):
        raise ValueError(f"robot.{key} must be a 4x4 nested list, got shape {arr.shape}")
    if not np.allclose(arr[3], [0, 0, 0, 1]) or not np.allclose(arr[:3, :3] @ arr[:3, :3].T, np.eye(3), atol=1e-5):
        raise ValueError(f"robot.{key} must be a rigid transform (orthonormal rotation, last row 0 0 0 1)")
    return arr


@dataclass
class RobotSpec:
    """The contract's scene.robot attributes, validated against the URDF."""

    name: str
    urdf: str  # as given: absolute, or relative to pybullet_data's folder
    world_from_base: np.ndarray  # [4, 4] float64
    joint_names: list[str]
    q_start: np.ndarray  # [dof] float64
    tcp_link: str
    hand_from_tcp: np.ndarray  # [4, 4] float64, tcp_link frame -> TCP
    finger_joints: list[str]
    finger_opening: float  # metres between the fingers; each finger joint at half of it
    urdf_info: URDFInfo = field(repr=False, compare=False, default=None)

    @property
    def urdf_path(self) -> str:
        return resolve_urdf_path(self.urdf)

    @property
    def dof(self) -> int:
        return len(self.joint_names)

    @classmethod
    def from_config(cls, cfg: dict) -> "RobotSpec":
        cfg = dict(cfg)
        required = ["name", "urdf", "joint_names", "q_start", "tcp_link", "hand_from_tcp", "finger_joints", "finger_opening"]
        missing = [k for k in required if k not in cfg]
        if missing:
            raise ValueError(f"robot config is missing keys: {', '.join('robot.' + k for k in missing)}")
        path = resolve_urdf_path(str(cfg["urdf"]))
        if not os.path.isfile(path):
            raise FileNotFoundError(f"robot.urdf: URDF file not found: {path} (from robot.urdf = {cfg['urdf']!r})")
        info = URDFInfo.parse(path)
        joint_names = [str(j) for j in cfg["joint_names"]]
        finger_joints = [str(j) for j in cfg["finger_joints"]]
        unknown = [j for j in joint_names + finger_joints if j not in info.joints]
        if unknown:
            raise ValueError(f"robot.joint_names / robot.finger_joints: unknown joints in {path}: {unknown}")
        fixed = [j for j in joint_names if info.joints[j].type not in ("revolute", "prismatic")]
        if fixed:
            raise ValueError(f"robot.joint_names: joints {fixed} are not revolute/prismatic (continuous joints are unsupported)")
        if cfg["tcp_link"] not in info.links:
            raise ValueError(f"robot.tcp_link: unknown link {cfg['tcp_link']!r} in {path}")
        q_start = np.asarray(cfg["q_start"], dtype=np.float64)
        if q_start.shape != (len(joint_names),):
            raise ValueError(f"robot.q_start has {q_start.size} values for {len(joint_names)} joints")
        lower = np.array([info.joints[j].lower for j in joint_names])
        upper = np.array([info.joints[j].upper for j in joint_names])
        outside = [(j, float(v), float(lo), float(hi)) for j, v, lo, hi in zip(joint_names, q_start, lower, upper) if not lo <= v <= hi]
        if outside:
            raise ValueError(f"robot.q_start outside the URDF limits (joint, value, lower, upper): {outside}")
        opening = float(cfg["finger_opening"])
        for j in finger_joints:
            lo, hi = info.joints[j].lower, info.joints[j].upper
            if lo is not None and not lo - 1e-9 <= opening / 2 <= hi + 1e-9:
                raise ValueError(f"robot.finger_opening {opening}: half of it is outside {j}'s limits [{lo}, {hi}]")
        return cls(
            name=str(cfg["name"]),
            urdf=str(cfg["urdf"]),
            world_from_base=_matrix4(cfg.get("world_from_base", np.eye(4)), "world_from_base"),
            joint_names=joint_names,
            q_start=q_start,
            tcp_link=str(cfg["tcp_link"]),
            hand_from_tcp=_matrix4(cfg["hand_from_tcp"], "hand_from_tcp"),
            finger_joints=finger_joints,
            finger_opening=opening,
            urdf_info=info,
        )

    def to_attrs(self) -> dict:
        """The contract's scene.robot dict (JSON-ready, urdf as given)."""
        return {
            "name": self.name,
            "urdf": self.urdf,
            "world_from_base": self.world_from_base.tolist(),
            "joint_names": list(self.joint_names),
            "q_start": [float(v) for v in self.q_start],
            "tcp_link": self.tcp_link,
            "hand_from_tcp": self.hand_from_tcp.tolist(),
            "finger_joints": list(self.finger_joints),
            "finger_opening": float(self.finger_opening),
        }
