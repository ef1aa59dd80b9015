# @package _global_
# Baseline: the tabletop_mugs FCN with the depth channel blanked (does the image matter?).
defaults:
  - override /corpus: mugs_bowls
  - override /environment: tabletop
name: tabletop_mugs_blind
scene:
  n_objects: 3
model:
  blank_depth: true
