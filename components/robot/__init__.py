"""The robot: config (RobotSpec), batched kinematics (RobotModel) and batched IK (solve_ik). Exports load on first
use (components/lazy.py)."""
from components.lazy import lazy_exports

_EXPORTS = {"IKParams": "ik_params", "IKResult": "ik", "MultiIKResult": "ik", "solve_ik": "ik", "solve_ik_multi": "ik",
            "RobotModel": "model", "RobotSpec": "model"}
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
__all__ = list(_EXPORTS)
