"""The robot's batched kinematic model (`RobotModel`).

`RobotModel` wraps a pytorch_kinematics chain built from the URDF and adds what the labelling needs:
world-frame FK of every link with collision geometry (finger joints held at finger_opening / 2), the
TCP pose and its Jacobian, joint limits read from the URDF's <limit> tags, and the links' collision
meshes (link frame) parsed from the URDF's <collision> elements.

The URDF reading lives in components/robot/urdf.py, the config in components/robot/spec.py; their
public names are re-exported here, where the code base has always imported them from.
"""
from __future__ import annotations

import os
from functools import cached_property

import numpy as np
import torch
import trimesh

from components.robot.spec import RobotSpec
from components.robot.urdf import URDFInfo, URDFJoint, quiet_urdf_parser, pybullet_data_dir, resolve_urdf_path

__all__ = ["RobotModel", "RobotSpec", "URDFInfo", "URDFJoint", "pybullet_data_dir", "resolve_urdf_path"]

Tensor = torch.Tensor


def _homogeneous(rot: Tensor, trans: Tensor) -> Tensor:
    """[B, 3, 3], [B, 3] -> [B, 4, 4]."""
    bottom = torch.zeros(rot.shape[0], 1, 4, device=rot.device, dtype=rot.dtype)
    bottom[:, 0, 3] = 1
    return torch.cat([torch.cat([rot, trans[:, :, None]], dim=2), bottom], dim=1)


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
        quiet_urdf_parser()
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

    def _at_start(self, slot: str, compute):
        """compute(q_start [1, dof]) once per model (again if q_start changed): every checker and proof built for a
        scene reads it (read-only)."""
        cached = self.__dict__.get(slot)
        if cached is None or not torch.equal(cached[0], self.q_start):
            with torch.no_grad():
                cached = (self.q_start.clone(), compute(self.q_start[None]))
            setattr(self, slot, cached)
        return cached[1]

    def start_poses(self) -> dict[str, Tensor]:
        """fk_links at q_start ({link: [1, 4, 4]}), computed once per model."""
        return self._at_start("_start_poses", self.fk_links)

    def start_joint_origins(self) -> list[np.ndarray]:
        """[dof] world origins [3] float64 of the arm joints at q_start, computed once per model."""
        return self._at_start("_start_origins", lambda q: [o[0].double().cpu().numpy()
                                                            for o in self._joint_frames(q, True)[2]])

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
