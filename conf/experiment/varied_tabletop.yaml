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
loss:
  # 31% of its labels are reachable: at the default 0.25 the focal loss leans the model to "unreachable" at
  # p = 0.5 (session 14, path channels at 2,400 scenes: recall 62.9 at 0.25; at 0.5 accuracy 87.3 -> 91.2 at
  # p = 0.5, AUROC 97.7 / 97.5; docs/experiments.md)
  alpha: 0.5
