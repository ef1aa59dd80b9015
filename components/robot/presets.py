"""The default robot config (the Franka Panda shipped with pybullet_data), as a contract-shaped dict."""
from __future__ import annotations

import copy

PANDA_CONFIG = {
    "name": "panda",
    "urdf": "franka_panda/panda.urdf",
    "world_from_base": [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]],
    "joint_names": [f"panda_joint{i}" for i in range(1, 8)],
    "q_start": [0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398],
    "tcp_link": "panda_hand",
    # The TCP between the fingertips, 0.1034 m along the hand's z axis.
    "hand_from_tcp": [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.1034], [0.0, 0.0, 0.0, 1.0]],
    "finger_joints": ["panda_finger_joint1", "panda_finger_joint2"],
    "finger_opening": 0.08,
}


def panda_config(**overrides) -> dict:
    cfg = copy.deepcopy(PANDA_CONFIG)
    cfg.update(overrides)
    return cfg
