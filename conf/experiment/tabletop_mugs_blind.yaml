# @package _global_
# Baseline: the tabletop_mugs FCN with the depth channel blanked (does the image matter?).
defaults:
  - override /corpus: mugs_bowls
  - override /environment: tabletop
  - override /scale: cpu_12_epochs  # 12 epochs at the cpu scale (scale=paper overrides it)
name: tabletop_mugs_blind
scene:
  n_objects: 3
model:
  blank_depth: true
