defaults:
  - /schema/planner@_here_: snap_multi  # its typed schema (pipeline/schema.py)
  - _self_
name: snap_multi  # reachable when the straight joint-space path from q_start to any of the IK solutions is free
k: 8  # IK solutions per grasp from k deterministic starts (besides the ik artifact's own)
max_joint_step: 0.05  # radians between waypoints
