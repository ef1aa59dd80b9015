"""Prune grasps whose gripper, open and placed at the grasp pose, already touches the environment."""
from __future__ import annotations

import numpy as np

from components.collision.checker import RobotCollisionChecker


def prune_gripper(checker: RobotCollisionChecker, poses) -> np.ndarray:
    """[m] bool in_collision for world_from_tcp poses [m, 4, 4] (NaN poses count as not in collision)."""
    return checker.gripper_in_collision(np.asarray(poses, dtype=np.float64))
