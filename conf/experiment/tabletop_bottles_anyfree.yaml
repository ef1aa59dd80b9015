# @package _global_
# The seed's 4.3.2: the +bottles row labelled "reachable when any IK solution is collision-free at the goal".
defaults:
  - override /corpus: mugs_bowls_bottles
  - override /environment: tabletop
  - override /planner: ik_any_free
name: tabletop_bottles_anyfree
scene:
  n_objects: 3
