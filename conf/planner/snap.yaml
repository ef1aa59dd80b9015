defaults:
  - /schema/planner@_here_: snap  # its typed schema (pipeline/schema.py)
  - _self_
name: snap  # straight line in joint space from q_start, collision-checked along the path
max_joint_step: 0.05  # radians between waypoints
continuous: true  # "reachable" proven between the waypoints too (conservative advancement: components/collision/continuous.py)
continuous_sphere_depth: 0  # bisections with the sphere bounds alone before exact (FCL) distances
continuous_max_depth: 8  # bisections of a waypoint step before a segment counts as unproven (a path collision)
