"""Reading a URDF: where it lives (pybullet_data's folder or a path), its links, joints (type, limits,
origin) and <collision> elements, parsed with the standard library alone (no pybullet, no torch)."""
from __future__ import annotations

import hashlib
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import numpy as np


def pybullet_data_dir() -> str:
    import pybullet_data

    return pybullet_data.getDataPath()


def resolve_urdf_path(urdf: str) -> str:
    """Absolute path of `urdf` (absolute, or relative to pybullet_data's folder, as the contract says)."""
    if os.path.isabs(urdf):
        return urdf
    return os.path.join(pybullet_data_dir(), urdf)


def _rpy_matrix(rpy) -> np.ndarray:
    """URDF rpy (fixed axes X, then Y, then Z) -> 3x3: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _origin_matrix(element) -> np.ndarray:
    """4x4 from a URDF <origin xyz rpy> child of `element` (identity when absent)."""
    out = np.eye(4)
    origin = element.find("origin") if element is not None else None
    if origin is not None:
        out[:3, :3] = _rpy_matrix([float(v) for v in origin.get("rpy", "0 0 0").split()])
        out[:3, 3] = [float(v) for v in origin.get("xyz", "0 0 0").split()]
    return out


@dataclass(frozen=True)
class URDFJoint:
    name: str
    type: str  # revolute | prismatic | fixed | continuous ...
    parent: str
    child: str
    lower: float | None
    upper: float | None
    parent_from_joint: np.ndarray = field(default_factory=lambda: np.eye(4), repr=False)  # [4, 4], <origin>
    axis: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]), repr=False)  # [3], joint frame


@dataclass
class URDFInfo:
    """The parts of a URDF the labelling needs, parsed with the standard library."""

    path: str
    sha256: str
    links: list[str]
    joints: dict[str, URDFJoint]
    collisions: dict[str, list[tuple[str, np.ndarray, np.ndarray]]]  # link -> [(mesh file, link_from_geom, scale)]

    @classmethod
    def parse(cls, path: str) -> "URDFInfo":
        with open(path, "rb") as f:
            data = f.read()
        root = ET.fromstring(data)
        folder = os.path.dirname(path)
        links = [link.get("name") for link in root.findall("link")]
        joints = {}
        for joint in root.findall("joint"):
            limit = joint.find("limit")
            lower = float(limit.get("lower")) if limit is not None and limit.get("lower") is not None else None
            upper = float(limit.get("upper")) if limit is not None and limit.get("upper") is not None else None
            joints[joint.get("name")] = URDFJoint(
                joint.get("name"), joint.get("type"), joint.find("parent").get("link"),
                joint.find("child").get("link"), lower, upper, _origin_matrix(joint),
                np.array([float(v) for v in (joint.find("axis").get("xyz") if joint.find("axis") is not None else "1 0 0").split()]),
            )
        collisions: dict[str, list] = {}
        for link in root.findall("link"):
            for collision in link.findall("collision"):
                mesh = collision.find("geometry/mesh")
                if mesh is None:
                    # Only mesh geometry is used by the Panda; fail loudly rather than silently ignore a primitive.
                    raise ValueError(f"{path}: link {link.get('name')}: only <mesh> collision geometry is supported")
                filename = mesh.get("filename")
                if filename.startswith("package://"):
                    # pybullet's convention: package:// is relative to the URDF's folder.
                    filename = filename[len("package://"):]
                if not os.path.isabs(filename):
                    filename = os.path.join(folder, filename)
                scale = np.array([float(v) for v in mesh.get("scale", "1 1 1").split()])
                collisions.setdefault(link.get("name"), []).append((filename, _origin_matrix(collision), scale))
        return cls(path, hashlib.sha256(data).hexdigest(), links, joints, collisions)

    def parent_joint(self, link: str) -> URDFJoint | None:
        for joint in self.joints.values():
            if joint.child == link:
                return joint
        return None

    def chain_joints(self, root: str, tip: str) -> list[URDFJoint]:
        """The joints from `root` down to `tip`, in order."""
        out, link = [], tip
        while link != root:
            joint = self.parent_joint(link)
            if joint is None:
                raise ValueError(f"{self.path}: link {tip} is not below {root}")
            out.append(joint)
            link = joint.parent
        return out[::-1]

    def descendants(self, link: str) -> list[str]:
        """`link` and every link below it in the tree, parents before children."""
        out, frontier = [link], [link]
        while frontier:
            parent = frontier.pop(0)
            for joint in self.joints.values():
                if joint.parent == parent:
                    out.append(joint.child)
                    frontier.append(joint.child)
        return out


def quiet_urdf_parser() -> None:
    """urdf_parser_py reports tags it does not know (<material> in <collision>) through a module-level hook:
    silence the hook itself. Redirecting sys.stderr instead is process-wide and not thread-safe (it swallowed
    other threads' output under executor=threads)."""
    from pytorch_kinematics.urdf_parser_py import xml_reflection
    from pytorch_kinematics.urdf_parser_py.xml_reflection import core

    core.on_error = xml_reflection.on_error = lambda message: None  # the package re-exports core's names
