"""Exact collision checks with python-fcl: robot links (convex hulls) vs environment meshes, and self-collision."""
from components.collision.checker import CheckStats, CollisionChecker, RobotCollisionChecker
from components.collision.self_collision import SelfCollisionPairs, compute_self_collision_pairs

__all__ = ["CheckStats", "CollisionChecker", "RobotCollisionChecker", "SelfCollisionPairs", "compute_self_collision_pairs"]
