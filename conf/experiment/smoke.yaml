# @package _global_
# Tiny scenes for CI: a handful of scenes at 64x48, a narrow model, two epochs.
defaults:
  - override /corpus: mugs_bowls
  - override /environment: tabletop
name: smoke
scene:
  n_objects: 3
  n_train: 6
  n_val: 1
  n_test: 3
camera:
  width: 64
  height: 48
grasps:
  max_proposals: 200
model:
  width: 0.0625
train:
  max_epochs: 2
