"""Label planners: gripper pruning, snap (straight joint-space line), the multi-solution planners
ik_any_free and snap_multi, depth_snap (from the depth image alone) and the label-noise measure. Exports load on
first use (components/lazy.py)."""
from components.lazy import lazy_exports

_EXPORTS = {"DepthOccupancy": "depth", "DepthRobot": "depth", "DepthSnapParams": "params",
            "depth_snap_plan_check": "depth", "candidate_solutions": "multi", "ik_any_free_plan_check": "multi",
            "snap_multi_plan_check": "multi", "label_noise": "noise", "prune_gripper": "prune",
            "PLANNER_SPECS": "registry", "PLANNERS": "registry", "PlannerSpec": "registry", "label_params": "registry",
            "planner_spec": "registry", "PlanCheckResult": "snap", "SnapParams": "params", "snap_plan_check": "snap"}
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
__all__ = list(_EXPORTS)
