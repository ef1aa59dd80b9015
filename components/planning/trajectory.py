"""The snap trajectory for one proposal seen in a depth image: pose -> IK -> straight joint-space path."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from components.geometry import grasp_frames_camera
from components.world.camera import Camera


@dataclass
class SnapTrajectory:
    world_from_tcp: np.ndarray  # [4, 4] the grasp pose
    q_goal: np.ndarray | None  # [dof] float32, None without an IK solution
    waypoints: np.ndarray  # [W, dof] float32, q_start first, q_goal last (empty without a solution)


def proposal_pose(depth: np.ndarray, camera: Camera, u: int, v: int, theta: float, sigma: float,
                  normal_camera: np.ndarray) -> np.ndarray:
    """world_from_tcp by the contract's formula, the surface point taken from the depth image."""
    z = float(depth[v, u])
    if not z > 0:
        raise ValueError(f"proposal at pixel (u={u}, v={v}) has no depth return")
    point = z * np.array([(u + 0.5 - camera.cx) / camera.fx, (v + 0.5 - camera.cy) / camera.fy, 1.0])
    frame = grasp_frames_camera(point[None], np.asarray(normal_camera, np.float64)[None], np.array([theta]),
                                np.array([sigma]))[0]
    return camera.world_from_camera @ frame


def snap_trajectory(model, world_from_tcp: np.ndarray, ik_params, max_joint_step: float) -> SnapTrajectory:
    from components.planning.snap import linear_waypoints, waypoint_counts
    from components.robot.ik import solve_ik

    result = solve_ik(model, world_from_tcp[None], ik_params)
    if not bool(result.ok[0]):
        return SnapTrajectory(world_from_tcp, None, np.zeros((0, model.spec.dof), np.float32))
    q_start = np.asarray(model.spec.q_start, np.float32)
    q_goal = result.q[0].astype(np.float32)
    counts = waypoint_counts(q_start, q_goal[None], max_joint_step)
    waypoints, _ = linear_waypoints(q_start, q_goal[None], counts)
    return SnapTrajectory(world_from_tcp, q_goal, waypoints)
