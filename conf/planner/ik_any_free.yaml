defaults:
  - /schema/planner@_here_: ik_any_free  # its typed schema (pipeline/schema.py)
  - _self_
name: ik_any_free  # the seed's 4.3.2: reachable when any of the IK solutions is collision-free at the goal
k: 8  # IK solutions per grasp from k deterministic starts (besides the ik artifact's own)
max_joint_step: 0.05  # unused (no path: the goal configuration alone); kept for the config checks
