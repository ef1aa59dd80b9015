"""Label planners: gripper pruning, snap (straight joint-space line), the multi-solution planners
ik_any_free and snap_multi, depth_snap (from the depth image alone) and the label-noise measure."""
from components.planning.depth import DepthOccupancy, DepthRobot, DepthSnapParams, depth_snap_plan_check
from components.planning.multi import candidate_solutions, ik_any_free_plan_check, snap_multi_plan_check
from components.planning.noise import label_noise
from components.planning.prune import prune_gripper
from components.planning.registry import PLANNER_SPECS, PLANNERS, PlannerSpec, label_params, planner_spec
from components.planning.snap import PlanCheckResult, SnapParams, snap_plan_check

__all__ = ["PLANNERS", "PLANNER_SPECS", "PlannerSpec", "label_params", "planner_spec", "DepthOccupancy", "DepthRobot", "DepthSnapParams", "PlanCheckResult", "SnapParams",
           "candidate_solutions", "depth_snap_plan_check", "ik_any_free_plan_check", "label_noise", "prune_gripper",
           "snap_multi_plan_check", "snap_plan_check"]
