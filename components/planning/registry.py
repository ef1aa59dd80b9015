"""The label planners, each with what it needs: the plan_check stage looks a planner up here, and its key
holds only the settings that change that planner's labels.

A planner declares: the config subtrees it reads besides `planner` (`collision` for the planners that
run the collision checker, `ik` for those that solve IK again for more solutions), the per-scene input
it reads besides scene / grasps / ik (`prune` for the checker planners, `render` for depth_snap), and
the `planner.*` keys it ignores (kept in the shared config for the config checks of other planners).
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PlannerSpec:
    name: str
    reads: tuple[str, ...]  # config subtrees besides `planner`
    extra_input: str  # "prune" | "render"
    ignores: tuple[str, ...] = ()  # planner.* keys without effect on its labels
    multi_solution: bool = False  # solves IK again for k solutions per grasp (reads planner.k and `ik`)


PLANNER_SPECS: dict[str, PlannerSpec] = {
    "snap": PlannerSpec("snap", reads=("collision",), extra_input="prune"),
    # no path: the goal configuration alone, so the waypoint step does not matter
    "ik_any_free": PlannerSpec("ik_any_free", reads=("collision", "ik"), extra_input="prune",
                               ignores=("max_joint_step",), multi_solution=True),
    "snap_multi": PlannerSpec("snap_multi", reads=("collision", "ik"), extra_input="prune", multi_solution=True),
    # plans on the depth image: no meshes, no collision checker
    "depth_snap": PlannerSpec("depth_snap", reads=(), extra_input="render"),
}
PLANNERS = tuple(PLANNER_SPECS)


def planner_spec(planner: dict) -> PlannerSpec:
    name = planner.get("name")
    if name not in PLANNER_SPECS:
        raise ValueError(f"planner={name!r} is not one of {', '.join(PLANNERS)}")
    return PLANNER_SPECS[name]


def label_params(params: dict, subtrees: tuple[str, ...] = ("collision", "ik")) -> dict:
    """A label stage's params ({"planner": ..., and those of `subtrees` it was given}) cut to what the
    planner reads: the subtrees it does not read and the planner keys it ignores are dropped."""
    spec = planner_spec(params["planner"])
    out = {"planner": {k: v for k, v in params["planner"].items() if k not in spec.ignores}}
    for subtree in subtrees:
        if subtree in params and subtree in spec.reads:
            out[subtree] = params[subtree]
    return out
