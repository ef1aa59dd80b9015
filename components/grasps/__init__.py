"""Grasp proposals on object pixels (the `grasps` artifact)."""
from components.grasps.params import GraspParams
from components.grasps.sampler import GraspProposals, propose_grasps

__all__ = ["GraspParams", "GraspProposals", "propose_grasps"]
