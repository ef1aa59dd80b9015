"""The robot: its config (`RobotSpec`, the contract's scene.robot attrs) and a batched kinematic model.

`RobotModel` wraps a pytorch_kinematics chain built from the URDF and adds what the labelling needs:
world-frame FK of every link with collision geometry (finger joints held at finger_opening / 2), the
TCP pose and its Jacobian, joint limits read from the URDF's <limit> tags, and the links' collision
meshes (link frame) parsed from the URDF's <collision> elements.
"""
from __future__ import annotations

import hashlib
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import torch
import trimesh

Tensor = torch.Tensor


def pybullet_data_dir() -> str:
    import pybullet_data

    return pybullet_data.getDataPath()


def resolve_urdf_path(urdf: str) -> str:
    """Absolute path of `urdf` (absolute, or relative to pybullet_data's folder, as the contract says)."""
    if os.path.isabs(urdf):
        return urdf
    return os.path.join(pybullet_data_dir(), urdf)


def _matrix4(value, key: str) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (4, 4):
        raise ValueError(f"robot.{key} must be a 4x4 nested list, got shape {arr.shape}")
    if not np.allclose(arr[3], [0, 0, 0, 1]) or not np.allclose(arr[:3, :3] @ arr[:3, :3].T, np.eye(3), atol=1e-5):
        raise ValueError(f"robot.{key} must be a rigid transform (orthonormal rotation, last row 0 0 0 1)")
    return arr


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


def _homogeneous(rot: Tensor, trans: Tensor) -> Tensor:
    """[B, 3, 3], [B, 3] -> [B, 4, 4]."""
    bottom = torch.zeros(rot.shape[0], 1, 4, device=rot.device, dtype=rot.dtype)
    bottom[:, 0, 3] = 1
    return torch.cat([torch.cat([rot, trans[:, :, None]], dim=2), bottom], dim=1)


def _quiet_urdf_parser() -> None:
    """urdf_parser_py reports tags it does not know (<material> in <collision>) through a module-level hook:
    silence the hook itself. Redirecting sys.stderr instead is process-wide and not thread-safe (it swallowed
    other threads' output under executor=threads)."""
    from pytorch_kinematics.urdf_parser_py import xml_reflection
    from pytorch_kinematics.urdf_parser_py.xml_reflection import core

    core.on_error = xml_reflection.on_error = lambda message: None  # the package re-exports core's names


class RobotModel:
    """Batched kinematics of one robot (torch, one device and dtype)."""

    def __init__(self, spec: RobotSpec, device: str | torch.device = "cpu", dtype: torch.dtype = torch.float32):
        import pytorch_kinematics as pk

        self.spec = spec
        self.device = torch.device(device)
        self.dtype = dtype
        self.urdf = spec.urdf_info or URDFInfo.parse(spec.urdf_path)
        with open(spec.urdf_path, "rb") as f:
            data = f.read()
        _quiet_urdf_parser()
        self.chain = pk.build_chain_from_urdf(data).to(device=self.device, dtype=dtype)
        self.root_link = self.chain._root.link.name if hasattr(self.chain, "_root") else self.urdf.links[0]
        self.serial_chain = pk.SerialChain(self.chain, spec.tcp_link, self.root_link, dtype=dtype, device=self.device)
        if self.serial_chain.get_joint_parameter_names() != spec.joint_names:
            raise ValueError(
                f"robot.joint_names {spec.joint_names} are not the joints from {self.root_link} to {spec.tcp_link}: "
                f"{self.serial_chain.get_joint_parameter_names()}"
            )
        self.dof = spec.dof
        self.lower = torch.tensor([self.urdf.joints[j].lower for j in spec.joint_names], device=self.device, dtype=dtype)  # [dof]
        self.upper = torch.tensor([self.urdf.joints[j].upper for j in spec.joint_names], device=self.device, dtype=dtype)  # [dof]
        self.q_start = torch.tensor(spec.q_start, device=self.device, dtype=dtype)  # [dof]
        # Every chain joint other than the arm's is held fixed: the fingers at opening / 2, anything else at 0.
        chain_joints = self.chain.get_joint_parameter_names()
        self._arm_columns = torch.tensor([chain_joints.index(j) for j in spec.joint_names], device=self.device)
        self._fixed_values = torch.zeros(len(chain_joints), device=self.device, dtype=dtype)
        for j in spec.finger_joints:
            if j in chain_joints:
                self._fixed_values[chain_joints.index(j)] = spec.finger_opening / 2
        self.collision_links = [link for link in self.urdf.links if link in self.urdf.collisions]
        below_tcp = set(self.urdf.descendants(spec.tcp_link))
        self.gripper_links = [link for link in self.collision_links if link in below_tcp]
        self.arm_links = [link for link in self.collision_links if link not in below_tcp]
        self._fk_frames = list(dict.fromkeys(self.collision_links + [spec.tcp_link]))
        self._fk_indices = self.chain.get_frame_indices(*self._fk_frames)
        self.world_from_base = torch.tensor(spec.world_from_base, device=self.device, dtype=dtype)  # [4, 4]
        self.hand_from_tcp = torch.tensor(spec.hand_from_tcp, device=self.device, dtype=dtype)  # [4, 4]
        self._build_tcp_chain()

    def _build_tcp_chain(self) -> None:
        """Precompute the serial chain root -> TCP as (fixed transform before each arm joint, axis, type).

        A hand-rolled FK + geometric Jacobian of the TCP alone: the IK inner loop needs both at once,
        and computing them in one pass is several times cheaper than pk's general FK and jacobian.
        """
        pre = np.eye(4)
        self._tcp_pre, self._tcp_axes, self._tcp_prismatic = [], [], []
        for joint in self.urdf.chain_joints(self.root_link, self.spec.tcp_link):
            pre = pre @ joint.parent_from_joint
            if joint.name in self.spec.joint_names:
                self._tcp_pre.append(pre)
                self._tcp_axes.append(joint.axis / np.linalg.norm(joint.axis))
                self._tcp_prismatic.append(joint.type == "prismatic")
                pre = np.eye(4)
            elif joint.type != "fixed":
                raise ValueError(f"joint {joint.name} between {self.root_link} and {self.spec.tcp_link} is not in robot.joint_names")
        post = pre @ self.spec.hand_from_tcp
        tensor = lambda a: torch.as_tensor(np.asarray(a), device=self.device, dtype=self.dtype)
        self._tcp_pre_t = tensor(self._tcp_pre)  # [dof, 4, 4]
        self._tcp_axes_t = tensor(self._tcp_axes)  # [dof, 3]
        self._tcp_post_t = tensor(post)  # [4, 4]: last joint frame -> TCP
        self._build_fast_chain()

    def _build_fast_chain(self) -> None:
        """The same chain in a form with few tensor ops per joint, plus every collision link's attachment.

        Each arm joint's motion about (along) its unit axis a is rewritten as A Rz(q) A^T (A Tz(q) A^T) with
        A e_z = a, and the A's are folded into the fixed transforms, so one joint costs a handful of column
        operations (R @ Rz only mixes R's first two columns). A collision link hangs from the frame after
        some arm joint (or the base) by a fixed transform: fixed joints, finger joints at finger_opening / 2
        and any other non-arm joint at 0 (as fk_links holds them).
        """
        def align(axis):  # a rotation A with A e_z = axis
            z = axis / np.linalg.norm(axis)
            helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
            x = np.cross(helper, z)
            x /= np.linalg.norm(x)
            out = np.eye(4)
            out[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
            return out if not np.allclose(z, [0, 0, 1]) else np.eye(4)

        def joint_motion(joint, value):
            out = np.eye(4)
            if joint.type == "fixed" or value == 0.0:
                return out
            axis = joint.axis / np.linalg.norm(joint.axis)
            if joint.type == "prismatic":
                out[:3, 3] = value * axis
            elif joint.type in ("revolute", "continuous"):
                k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
                out[:3, :3] = np.eye(3) + np.sin(value) * k + (1 - np.cos(value)) * (k @ k)
            return out

        held = {j: self.spec.finger_opening / 2 for j in self.spec.finger_joints}
        previous_align = np.eye(4)
        pre_folded, aligns = [], []
        for i in range(self.dof):
            joint = self.urdf.joints[self.spec.joint_names[i]]
            a = align(joint.axis)
            pre_folded.append(np.linalg.inv(previous_align) @ self._tcp_pre[i] @ a)
            aligns.append(a)
            previous_align = a
        tensor = lambda v: torch.as_tensor(np.asarray(v), device=self.device, dtype=self.dtype)
        pre = np.array(pre_folded)
        self._fast_pre_r, self._fast_pre_t = tensor(pre[:, :3, :3]), tensor(pre[:, :3, 3])
        post = np.linalg.inv(aligns[-1]) @ self._tcp_post_t.cpu().double().numpy() if self.dof else np.eye(4)
        self._fast_post_r, self._fast_post_t = tensor(post[:3, :3]), tensor(post[:3, 3])
        arm_child = {self.urdf.joints[j].child: i for i, j in enumerate(self.spec.joint_names)}
        attach_joint, attach_offset = [], []
        for link in self.collision_links:
            offset, current = np.eye(4), link
            while current != self.root_link and current not in arm_child:
                joint = self.urdf.parent_joint(current)
                if joint is None:
                    break
                offset = joint.parent_from_joint @ joint_motion(joint, held.get(joint.name, 0.0)) @ offset
                current = joint.parent
            k = arm_child.get(current, -1)  # -1: hangs from the base (root link)
            attach_joint.append(k)
            attach_offset.append((np.linalg.inv(aligns[k]) if k >= 0 else np.eye(4)) @ offset)
        self._link_attach = np.array(attach_joint, dtype=np.int64)  # [L] arm joint index, -1 = base
        offsets = np.array(attach_offset).reshape(-1, 4, 4)
        self._link_offset_r, self._link_offset_t = tensor(offsets[:, :3, :3]), tensor(offsets[:, :3, 3])
        self._base_r, self._base_t = self.world_from_base[:3, :3], self.world_from_base[:3, 3]

    def _joint_frames(self, q: Tensor, jacobian_data: bool) -> tuple[list, list, list]:
        """Folded frames after each arm joint's motion, as (R, t) with R stored columns-first ([3, B, 3]:
        R[k] is the k-th column of every rotation, so products with fixed matrices are single GEMMs and
        no op has to gather strided columns) and t [B, 3]; plus (axis, origin) [B, 3] per joint."""
        batch = q.shape[0]
        rot = self._base_r.T[:, None, :].expand(3, batch, 3).contiguous()
        trans = self._base_t.expand(batch, 3)
        sin, cos = torch.sin(q).T.contiguous()[:, :, None], torch.cos(q).T.contiguous()[:, :, None]  # [dof, B, 1]
        frames, axes, origins = [], [], []
        flat = (3, batch * 3)
        for i in range(self.dof):
            trans = trans + (self._fast_pre_t[i] @ rot.reshape(flat)).reshape(batch, 3)
            rot = (self._fast_pre_r[i].T @ rot.reshape(flat)).reshape(3, batch, 3)
            z = rot[2]
            if jacobian_data:
                axes.append(z)
                origins.append(trans)
            if self._tcp_prismatic[i]:
                trans = trans + q[:, i : i + 1] * z
            else:
                x, y, c, s = rot[0], rot[1], cos[i], sin[i]
                rot = torch.stack([c * x + s * y, c * y - s * x, z])
            frames.append((rot, trans))
        return frames, axes, origins

    def tcp_frame_and_jacobian(self, q) -> tuple[Tensor, Tensor, Tensor]:
        """(world R [B, 3, 3], world position [B, 3], geometric Jacobian [B, 6, dof]) of the TCP in one pass."""
        q = self._as_q(q)
        batch = q.shape[0]
        frames, axes, origins = self._joint_frames(q, True)
        rot, trans = frames[-1]
        flat = (3, batch * 3)
        tcp_t = trans + (self._fast_post_t @ rot.reshape(flat)).reshape(batch, 3)
        tcp_r = (self._fast_post_r.T @ rot.reshape(flat)).reshape(3, batch, 3).permute(1, 2, 0)  # [B, 3, 3]
        axes_t, origins_t = torch.stack(axes), torch.stack(origins)  # [dof, B, 3]
        linear = torch.linalg.cross(axes_t, tcp_t[None] - origins_t, dim=-1)
        if any(self._tcp_prismatic):
            prismatic = torch.tensor(self._tcp_prismatic, device=self.device)[:, None, None]
            linear = torch.where(prismatic, axes_t, linear)
            axes_t = torch.where(prismatic, torch.zeros_like(axes_t), axes_t)
        jac = torch.cat([linear, axes_t], dim=2).permute(1, 2, 0)  # [B, 6, dof]
        return tcp_r, tcp_t, jac

    def tcp_pose_and_jacobian(self, q) -> tuple[Tensor, Tensor]:
        """world_from_tcp [B, 4, 4] and the TCP's world-frame geometric Jacobian [B, 6, dof] in one pass."""
        rot, trans, jac = self.tcp_frame_and_jacobian(q)
        return _homogeneous(rot, trans), jac

    def points_on_links(self, q, groups: list[tuple[int, Tensor]]) -> Tensor:
        """World positions of link-fixed points: groups [(arm joint index or -1 for the base, points [S, 3]
        in that joint's folded frame)] -> [B, sum S, 3] (the order of the groups). See attachment_points."""
        q = self._as_q(q)
        batch = q.shape[0]
        frames, _, _ = self._joint_frames(q, False)
        base = (self._base_r.T[:, None, :].expand(3, batch, 3), self._base_t.expand(batch, 3))
        out = []
        for joint, points in groups:
            rot, trans = frames[joint] if joint >= 0 else base
            # sum_k points[:, k] * column k: [S, 3] @ [3, B*3] -> [S, B, 3]
            world = (points @ rot.reshape(3, batch * 3)).reshape(len(points), batch, 3) + trans[None]
            out.append(world)
        return torch.cat(out, 0).permute(1, 0, 2)

    def attachment_points(self, link_points: dict[str, np.ndarray]) -> list[tuple[int, Tensor, list[str]]]:
        """Points given in link frames {link: [S, 3]} -> groups for points_on_links, one per attach joint:
        [(joint, points [S', 3] in the folded frame, the links of the rows in order)]."""
        index = {link: i for i, link in enumerate(self.collision_links)}
        by_joint: dict[int, list] = {}
        for link, points in link_points.items():
            i = index[link]
            r = self._link_offset_r[i].cpu().double().numpy()
            t = self._link_offset_t[i].cpu().double().numpy()
            local = np.asarray(points, dtype=np.float64).reshape(-1, 3) @ r.T + t
            by_joint.setdefault(int(self._link_attach[i]), []).append((link, local))
        out = []
        for joint in sorted(by_joint):
            items = by_joint[joint]
            points = np.concatenate([p for _, p in items])
            names = [link for link, p in items for _ in range(len(p))]
            out.append((joint, torch.as_tensor(points, device=self.device, dtype=self.dtype), names))
        return out

    def link_frames(self, q) -> tuple[Tensor, Tensor]:
        """World rotations [B, L, 3, 3] and origins [B, L, 3] of every collision link (model.collision_links
        order), from the folded chain: the fast equivalent of fk_stacked(q, collision_links)."""
        q = self._as_q(q)
        batch = q.shape[0]
        frames, _, _ = self._joint_frames(q, False)
        frames = [(self._base_r.T[:, None, :].expand(3, batch, 3), self._base_t.expand(batch, 3))] + frames
        rots, transes = [], []
        for i, k in enumerate(self._link_attach.tolist()):
            rot, trans = frames[k + 1]
            flat = rot.reshape(3, batch * 3) if rot.is_contiguous() else rot.contiguous().reshape(3, batch * 3)
            transes.append(trans + (self._link_offset_t[i] @ flat).reshape(batch, 3))
            rots.append((self._link_offset_r[i].T @ flat).reshape(3, batch, 3).permute(1, 2, 0))
        return torch.stack(rots, 1), torch.stack(transes, 1)

    def _as_q(self, q) -> Tensor:
        q = torch.as_tensor(q, device=self.device, dtype=self.dtype)
        if q.dim() == 1:
            q = q[None]
        if q.shape[-1] != self.dof:
            raise ValueError(f"q must be [B, {self.dof}], got {tuple(q.shape)}")
        return q

    def _full_q(self, q: Tensor) -> Tensor:
        """[B, dof] arm joints -> [B, n_chain_joints] with the fixed joints filled in."""
        full = self._fixed_values.expand(q.shape[0], -1).clone()
        full[:, self._arm_columns] = q
        return full

    def fk_links(self, q) -> dict[str, Tensor]:
        """World-frame poses {link: [B, 4, 4]} of every link with collision geometry and of the tcp_link."""
        q = self._as_q(q)  # [B, dof]
        base_from = self.chain.forward_kinematics(self._full_q(q), frame_indices=self._fk_indices)
        return {name: self.world_from_base @ base_from[name].get_matrix() for name in self._fk_frames}

    def fk_stacked(self, q, links: list[str]) -> Tensor:
        """World poses of `links` stacked: [B, len(links), 4, 4]."""
        poses = self.fk_links(q)
        return torch.stack([poses[link] for link in links], dim=1)

    def tcp_pose(self, q) -> Tensor:
        """world_from_tcp [B, 4, 4] = world_from_base @ base_from_tcp_link @ hand_from_tcp."""
        return self.tcp_pose_and_jacobian(q)[0]

    def jacobian(self, q) -> Tensor:
        """Geometric Jacobian [B, 6, dof] of the TCP in the world frame: rows (v_x, v_y, v_z, w_x, w_y, w_z)."""
        return self.tcp_pose_and_jacobian(q)[1]

    def tcp_pose_pk(self, q) -> Tensor:
        """tcp_pose through pytorch_kinematics (the reference the hand-rolled chain is tested against)."""
        q = self._as_q(q)
        base_from_hand = self.serial_chain.forward_kinematics(q).get_matrix()  # [B, 4, 4]
        return self.world_from_base @ base_from_hand @ self.hand_from_tcp

    def jacobian_pk(self, q) -> Tensor:
        """jacobian through pytorch_kinematics (reference)."""
        q = self._as_q(q)
        tcp_in_hand = self.hand_from_tcp[:3, 3]  # pk's `locations` are offsets in the end frame
        jac = self.serial_chain.jacobian(q, locations=tcp_in_hand.expand(q.shape[0], 3))  # [B, 6, dof], base frame
        rot = self.world_from_base[:3, :3]
        return torch.cat([rot @ jac[:, :3], rot @ jac[:, 3:]], dim=1)

    def within_limits(self, q, atol: float = 0.0) -> Tensor:
        """[B] bool: every joint inside [lower - atol, upper + atol]."""
        q = self._as_q(q)
        return ((q >= self.lower - atol) & (q <= self.upper + atol)).all(dim=-1)

    def random_configurations(self, n: int, seed: int) -> Tensor:
        """[n, dof] uniform within the limits, from np.random.default_rng(seed) (device independent)."""
        u = np.random.default_rng(seed).random((n, self.dof))
        lo, hi = self.lower.cpu().double().numpy(), self.upper.cpu().double().numpy()
        return torch.as_tensor(lo + u * (hi - lo), device=self.device, dtype=self.dtype)

    @cached_property
    def _collision_meshes(self) -> dict[str, trimesh.Trimesh]:
        out = {}
        for link, parts in self.urdf.collisions.items():
            meshes = []
            for filename, link_from_geom, scale in parts:
                if not os.path.isfile(filename):
                    raise FileNotFoundError(f"collision mesh of {link} not found: {filename} (from {self.spec.urdf_path})")
                loaded = trimesh.load(filename, force="mesh", process=False)
                # OBJ vertices come split by normals/uvs; merge them so the mesh is closed where the file is.
                mesh = trimesh.Trimesh(np.asarray(loaded.vertices) * scale, np.asarray(loaded.faces), process=True)
                mesh.apply_transform(link_from_geom)  # e.g. the right finger's rpy = 0 0 pi
                meshes.append(mesh)
            out[link] = meshes[0] if len(meshes) == 1 else trimesh.util.concatenate(meshes)
        return out

    def link_collision_meshes(self) -> dict[str, trimesh.Trimesh]:
        """{link: collision mesh in the LINK frame} for every link with <collision> geometry (copies)."""
        return {link: mesh.copy() for link, mesh in self._collision_meshes.items()}
