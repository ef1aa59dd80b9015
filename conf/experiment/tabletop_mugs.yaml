# @package _global_
# The seed's row 4.2.1: tabletop, mugs and bowls, three objects per scene.
defaults:
  - override /corpus: mugs_bowls
  - override /environment: tabletop
name: tabletop_mugs
scene:
  n_objects: 3
