# @package _global_
# The seed's +bottles row: tabletop, mugs, bowls and bottles, three objects per scene.
defaults:
  - override /corpus: mugs_bowls_bottles
  - override /environment: tabletop
name: tabletop_bottles
scene:
  n_objects: 3
