# @package _global_
# Scene-dependent labels: the table moves per scene, distractors block the arm, the camera rides on the
# robot's head (docs/worlds.md). Mugs and bowls, three targets per scene.
defaults:
  - override /corpus: mugs_bowls
  - override /environment: varied_tabletop
  - override /camera: head
name: varied_tabletop
scene:
  n_objects: 3
