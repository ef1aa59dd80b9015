"""Exact collision checks with python-fcl: robot links (convex hulls) vs environment meshes, and self-collision.
Exports load on first use (components/lazy.py)."""
from components.lazy import lazy_exports

_EXPORTS = {"CheckStats": "checker", "CollisionChecker": "checker", "RobotCollisionChecker": "checker",
            "SelfCollisionPairs": "self_collision", "compute_self_collision_pairs": "self_collision"}
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
__all__ = list(_EXPORTS)
