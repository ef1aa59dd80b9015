import itertools

import numpy as np
import pybullet as pb
import pytest
import torch
import trimesh

from components.collision.checker import RobotCollisionChecker
from components.robot.model import RobotModel, RobotSpec, resolve_urdf_path
from components.robot.presets import panda_config


def box(extents, centre):
    mesh = trimesh.creation.box(extents)
    mesh.apply_translation(centre)
    return mesh


@pytest.fixture(scope="module")
def model():
    return RobotModel(RobotSpec.from_config(panda_config()))


@pytest.fixture(scope="module")
def tcp_start(model):
    return model.tcp_pose(model.q_start)[0].double().numpy()


def test_gripper_box_through_hand_and_far(model, tcp_start):
    hand_centre = model.fk_links(model.q_start)["panda_hand"][0, :3, 3].double().numpy()
    checker = RobotCollisionChecker(model, [box((0.02, 0.3, 0.02), hand_centre)])
    far = tcp_start.copy()
    far[:3, 3] += [0.0, 0.8, 0.0]
    between_fingers = tcp_start.copy()  # the TCP itself lies between the open fingers: a tiny cube there is free
    between_fingers[:3, 3] = hand_centre + 5.0  # move the whole gripper away from the box
    assert checker.gripper_in_collision(np.stack([tcp_start, far, between_fingers])).tolist() == [True, False, False]
    # A small cube between the open fingers (at the TCP) does not touch them; a wide one does.
    free = RobotCollisionChecker(model, [box((0.01, 0.01, 0.01), tcp_start[:3, 3])])
    wide = RobotCollisionChecker(model, [box((0.02, 0.2, 0.02), tcp_start[:3, 3])])
    assert free.gripper_in_collision(tcp_start[None]).tolist() == [False]
    assert wide.gripper_in_collision(tcp_start[None]).tolist() == [True]


def test_gripper_wholly_inside_a_closed_mesh(model, tcp_start):
    # No triangle touches the hand, yet it is inside the solid: the containment probe must catch it.
    solid = RobotCollisionChecker(model, [box((1.0, 1.0, 1.0), tcp_start[:3, 3] + [0.0, 0.0, -0.05])])
    assert solid.gripper_in_collision(tcp_start[None]).tolist() == [True]


def test_q_start_free_and_self_collision_found(model):
    checker = RobotCollisionChecker(model, [])
    assert not checker.in_self_collision(model.q_start.numpy()[None])[0]
    assert checker.path_first_collision(model.q_start.numpy()[None]) == -1
    q = model.random_configurations(400, seed=21).numpy()
    folded = checker.in_self_collision(q)
    assert 0 < folded.sum() < len(q)
    # Independent check with pybullet: a contact between two non-excluded links at the first folded config.
    client = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(resolve_urdf_path(model.spec.urdf), useFixedBase=True, physicsClientId=client)
        index = {pb.getJointInfo(body, i, physicsClientId=client)[12].decode(): i for i in range(pb.getNumJoints(body, physicsClientId=client))}
        index["panda_link0"] = -1
        joints = {pb.getJointInfo(body, i, physicsClientId=client)[1].decode(): i for i in range(pb.getNumJoints(body, physicsClientId=client))}

        def pybullet_self_collision(config):
            for k, value in enumerate(config):
                pb.resetJointState(body, joints[f"panda_joint{k + 1}"], float(value), physicsClientId=client)
            for j in model.spec.finger_joints:
                pb.resetJointState(body, joints[j], model.spec.finger_opening / 2, physicsClientId=client)
            return any(
                pb.getClosestPoints(body, body, 0.0, index[a], index[b], physicsClientId=client)
                for a, b in checker.self_pairs.checked
            )

        agree = [pybullet_self_collision(config) == bool(ours) for config, ours in zip(q[:150], folded[:150])]
        assert pybullet_self_collision(q[np.argmax(folded)])
        assert not pybullet_self_collision(model.q_start.numpy())
        assert np.mean(agree) > 0.95
    finally:
        pb.disconnect(client)
    assert checker.path_first_collision(q[np.argmax(folded)][None]) == 0


def test_pairs_exclude_adjacent_and_rigid(model):
    checker = RobotCollisionChecker(model, [])
    checked = set(checker.self_pairs.checked)
    for pair in [("panda_link6", "panda_link7"), ("panda_hand", "panda_link7"), ("panda_leftfinger", "panda_rightfinger"),
                 ("panda_leftfinger", "panda_link7"), ("panda_link0", "panda_link1")]:
        assert tuple(sorted(pair)) not in checked
    assert ("panda_hand", "panda_link0") in checked and checker.self_pairs.seconds < 10
    # a pair never seen colliding in the samples is not proven free: it is checked like any other
    pairs = checker.self_pairs
    assert pairs.never and set(pairs.never) <= checked
    every = {tuple(sorted(p)) for p in itertools.combinations(checker.links, 2)}
    assert checked == every - set(pairs.adjacent) - set(pairs.always)


def test_agreement_with_pybullet_near_a_box(model):
    obstacle_centre, extents = np.array([0.4, 0.0, 0.35]), np.array([0.2, 0.2, 0.2])
    checker = RobotCollisionChecker(model, [box(extents, obstacle_centre)])
    rng = np.random.default_rng(31)  # configurations around q_start, whose hand hangs just beside the box
    q = np.clip(model.q_start.numpy() + rng.normal(0, 0.6, (200, 7)), model.lower.numpy(), model.upper.numpy()).astype(np.float32)
    ours = checker.in_environment_collision(q)
    client = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(resolve_urdf_path(model.spec.urdf), useFixedBase=True, physicsClientId=client)
        shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=(extents / 2).tolist(), physicsClientId=client)
        obstacle = pb.createMultiBody(0, shape, basePosition=obstacle_centre.tolist(), physicsClientId=client)
        joints = {pb.getJointInfo(body, i, physicsClientId=client)[1].decode(): i for i in range(pb.getNumJoints(body, physicsClientId=client))}
        theirs = []
        for config in q:
            for k, value in enumerate(config):
                pb.resetJointState(body, joints[f"panda_joint{k + 1}"], float(value), physicsClientId=client)
            for j in model.spec.finger_joints:
                pb.resetJointState(body, joints[j], model.spec.finger_opening / 2, physicsClientId=client)
            theirs.append(any(p[8] <= 0 for p in pb.getClosestPoints(body, obstacle, 0.0, physicsClientId=client)))
    finally:
        pb.disconnect(client)
    theirs = np.array(theirs)
    agreement = float((ours == theirs).mean())
    print(f"\nFCL vs pybullet, 200 configs near a box: agreement {agreement:.3f}, collisions ours {ours.sum()} / pybullet {theirs.sum()}")
    assert 0.1 < ours.mean() < 0.9  # both outcomes well represented
    assert agreement >= 0.97
