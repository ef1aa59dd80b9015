import os
import xml.etree.ElementTree as ET

import numpy as np
import pybullet as pb
import pytest
import torch

from components.robot.model import RobotModel, RobotSpec, resolve_urdf_path
from components.robot.presets import panda_config


@pytest.fixture(scope="module")
def model():
    return RobotModel(RobotSpec.from_config(panda_config()))


def test_spec_round_trip_and_errors(tmp_path):
    spec = RobotSpec.from_config(panda_config())
    assert spec.to_attrs() == {**panda_config(), "world_from_base": np.eye(4).tolist()}
    assert RobotSpec.from_config(spec.to_attrs()).to_attrs() == spec.to_attrs()
    missing = str(tmp_path / "nope.urdf")
    with pytest.raises(FileNotFoundError, match="robot.urdf") as info:
        RobotSpec.from_config(panda_config(urdf=missing))
    assert missing in str(info.value)
    with pytest.raises(ValueError, match="panda_joint99"):
        RobotSpec.from_config(panda_config(joint_names=[f"panda_joint{i}" for i in range(1, 7)] + ["panda_joint99"]))
    with pytest.raises(ValueError, match="no_such_link"):
        RobotSpec.from_config(panda_config(tcp_link="no_such_link"))
    with pytest.raises(ValueError, match="outside the URDF limits"):
        RobotSpec.from_config(panda_config(q_start=[0.0, -0.785398, 0.0, 0.5, 0.0, 1.570796, 0.785398]))


def test_limits_equal_urdf(model):
    root = ET.parse(resolve_urdf_path("franka_panda/panda.urdf")).getroot()
    limits = {j.get("name"): j.find("limit") for j in root.findall("joint")}
    lower = [float(limits[n].get("lower")) for n in model.spec.joint_names]
    upper = [float(limits[n].get("upper")) for n in model.spec.joint_names]
    assert model.lower.tolist() == pytest.approx(lower, abs=1e-6)
    assert model.upper.tolist() == pytest.approx(upper, abs=1e-6)
    assert lower[3] == -3.1416 and upper[5] == 3.8223


def test_links_and_gripper(model):
    assert model.gripper_links == ["panda_hand", "panda_leftfinger", "panda_rightfinger"]
    assert "panda_link8" not in model.collision_links and len(model.collision_links) == 11
    meshes = model.link_collision_meshes()
    # The right finger's collision origin is rpy = 0 0 pi: it mirrors the left finger about z.
    left, right = meshes["panda_leftfinger"], meshes["panda_rightfinger"]
    assert left.bounds[1, 1] > 0.02 and right.bounds[0, 1] < -0.02
    assert np.allclose(np.sort(right.vertices[:, 1]), np.sort(-left.vertices[:, 1]), atol=1e-9)


def _pybullet_link_poses(q_list, opening=0.08, world_from_base=np.eye(4)):
    client = pb.connect(pb.DIRECT)
    try:
        from scipy.spatial.transform import Rotation

        quat = Rotation.from_matrix(world_from_base[:3, :3]).as_quat()
        body = pb.loadURDF(resolve_urdf_path("franka_panda/panda.urdf"), world_from_base[:3, 3].tolist(), quat.tolist(),
                           useFixedBase=True, physicsClientId=client)
        names = {pb.getJointInfo(body, i, physicsClientId=client)[12].decode(): i for i in range(pb.getNumJoints(body, physicsClientId=client))}
        joints = {pb.getJointInfo(body, i, physicsClientId=client)[1].decode(): i for i in range(pb.getNumJoints(body, physicsClientId=client))}
        out = []
        for q in q_list:
            for k, value in enumerate(q):
                pb.resetJointState(body, joints[f"panda_joint{k + 1}"], float(value), physicsClientId=client)
            for j in ("panda_finger_joint1", "panda_finger_joint2"):
                pb.resetJointState(body, joints[j], opening / 2, physicsClientId=client)
            poses = {"panda_link0": world_from_base}  # the base frame is where loadURDF put it
            for name, index in names.items():
                state = pb.getLinkState(body, index, computeForwardKinematics=True, physicsClientId=client)
                pose = np.eye(4)
                pose[:3, :3] = np.array(pb.getMatrixFromQuaternion(state[5])).reshape(3, 3)
                pose[:3, 3] = state[4]  # the URDF link frame, not the inertial frame
                poses[name] = pose
            out.append(poses)
        return out
    finally:
        pb.disconnect(client)


@pytest.mark.parametrize("shifted", [False, True])
def test_fk_matches_pybullet(shifted):
    world_from_base = np.eye(4)
    if shifted:  # a non-identity base: rotated about z and moved
        c, s = np.cos(0.7), np.sin(0.7)
        world_from_base[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
        world_from_base[:3, 3] = [-0.3, 0.2, 0.05]
    model = RobotModel(RobotSpec.from_config(panda_config(world_from_base=world_from_base.tolist())), dtype=torch.float64)
    q = torch.cat([model.q_start[None], model.random_configurations(5, seed=3)])
    expected = _pybullet_link_poses(q.numpy(), world_from_base=world_from_base)
    ours = model.fk_links(q)
    for k in range(len(q)):
        for link in model.collision_links:
            assert np.abs(ours[link][k].numpy() - expected[k][link]).max() < 1e-5, (k, link)
        # TCP = hand frame @ hand_from_tcp; pybullet's panda_grasptarget sits 0.105 along the same axis.
        tcp = model.tcp_pose(q[k : k + 1])[0].numpy()
        assert np.abs(tcp - expected[k]["panda_hand"] @ model.spec.hand_from_tcp).max() < 1e-5
        assert np.abs(tcp[:3, 3] - expected[k]["panda_grasptarget"][:3, 3]).max() < 0.0017 + 1e-6


def test_tcp_jacobian_against_pk_and_finite_differences(model):
    q = model.random_configurations(64, seed=5)
    assert torch.allclose(model.tcp_pose(q), model.tcp_pose_pk(q), atol=1e-5)
    assert torch.allclose(model.jacobian(q), model.jacobian_pk(q), atol=1e-5)
    model64 = RobotModel(model.spec, dtype=torch.float64)
    q = q.double()[:8]
    jac = model64.jacobian(q)
    eps = 1e-6
    for j in range(model64.dof):
        dq = torch.zeros_like(q)
        dq[:, j] = eps
        plus, minus = model64.tcp_pose(q + dq), model64.tcp_pose(q - dq)
        velocity = (plus[:, :3, 3] - minus[:, :3, 3]) / (2 * eps)
        rot_rate = (plus[:, :3, :3] - minus[:, :3, :3]) / (2 * eps) @ model64.tcp_pose(q)[:, :3, :3].transpose(1, 2)
        omega = torch.stack([rot_rate[:, 2, 1], rot_rate[:, 0, 2], rot_rate[:, 1, 0]], 1)
        assert torch.allclose(jac[:, :3, j], velocity, atol=1e-6)
        assert torch.allclose(jac[:, 3:, j], omega, atol=1e-6)
