"""The robot: config (RobotSpec), batched kinematics (RobotModel) and batched IK (solve_ik)."""
from components.robot.ik import IKParams, IKResult, solve_ik
from components.robot.model import RobotModel, RobotSpec

__all__ = ["IKParams", "IKResult", "RobotModel", "RobotSpec", "solve_ik"]
