# @package _global_
# The seed's row 4.2.1: tabletop, mugs and bowls, three objects per scene.
defaults:
  - override /corpus: mugs_bowls
  - override /environment: tabletop
  - override /scale: cpu_12_epochs  # 12 epochs at the cpu scale (scale=paper overrides it)
name: tabletop_mugs
scene:
  n_objects: 3
