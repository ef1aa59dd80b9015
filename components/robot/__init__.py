"""The robot: config (RobotSpec), batched kinematics (RobotModel) and batched IK (solve_ik)."""
from components.robot.ik import IKParams, IKResult, MultiIKResult, solve_ik, solve_ik_multi
from components.robot.model import RobotModel, RobotSpec

__all__ = ["IKParams", "IKResult", "MultiIKResult", "solve_ik_multi", "RobotModel", "RobotSpec", "solve_ik"]
