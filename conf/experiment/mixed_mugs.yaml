# @package _global_
# The seed's mixed dataset: tabletop and box scenes of mugs and bowls (1000 + 1000 train, 20 + 20 test at paper scale).
defaults:
  - override /corpus: mugs_bowls
  - override /environment: mixed
name: mixed_mugs
scene:
  n_objects: 3
