# A table whose height, distance and yaw change per scene, distractors between the robot and the
# targets: docs/worlds.md, components/world/varied.py. Table frame: origin at the middle of the top's
# near edge, x' away from the robot.
defaults:
  - /schema/environment@_here_: varied_tabletop  # its typed schema (pipeline/schema.py)
  - _self_
name: varied_tabletop
table:
  depth: 0.8  # along x'
  width: 1.0  # along y'
  thickness: 0.05
  near_x_range: [0.22, 0.38]  # world x of the near edge's middle
  top_z_range: [-0.15, 0.15]
  yaw_deg_range: [-25.0, 25.0]
placement:  # target origins, table frame
  x_range: [0.06, 0.5]
  y_range: [-0.3, 0.3]
obstacles:  # distractors: obstacle mesh, never grasp targets
  count_range: [2, 4]
  shapes: [box, cylinder, bottle]
  width_range: [0.04, 0.10]  # box sides, cylinder / bottle diameters
  height_range: [0.12, 0.30]
  max_top_z: 0.45  # world z; the Panda's fingertips are at 0.478 in q_start
  front_share: 0.6  # anchored in front of a target (towards the robot), else beside it
  front_spread_deg: 20.0
  gap_range: [0.01, 0.06]  # between the bounding discs of a distractor and its target
workspace:  # the Panda's reach around its shoulder; each target must be at least partly inside
  center: [0.0, 0.0, 0.333]
  radius: 0.8
clearance: 0.005
max_attempts: 200
restarts: 10
