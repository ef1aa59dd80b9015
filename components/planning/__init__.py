"""Label planners: gripper pruning and the snap (straight joint-space line) plan check."""
from components.planning.prune import prune_gripper
from components.planning.snap import PlanCheckResult, SnapParams, snap_plan_check

__all__ = ["PlanCheckResult", "SnapParams", "prune_gripper", "snap_plan_check"]
