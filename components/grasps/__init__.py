"""Grasp proposals on object pixels (the `grasps` artifact). Exports load on first use (components/lazy.py)."""
from components.lazy import lazy_exports

_EXPORTS = {"GraspParams": "params", "GraspProposals": "sampler", "propose_grasps": "sampler"}
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
__all__ = list(_EXPORTS)
