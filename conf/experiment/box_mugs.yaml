# @package _global_
# The seed's box row: mugs and bowls inside an open box on the table, three objects per scene.
defaults:
  - override /corpus: mugs_bowls
  - override /environment: box
name: box_mugs
scene:
  n_objects: 3
