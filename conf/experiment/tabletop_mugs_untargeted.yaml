# @package _global_
# The seed's ablation: the focal loss over every pixel instead of proposal pixels only.
defaults:
  - override /corpus: mugs_bowls
  - override /environment: tabletop
name: tabletop_mugs_untargeted
scene:
  n_objects: 3
loss:
  targeted: false
