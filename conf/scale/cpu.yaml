# @package _global_
# Sized for a 2-core CPU machine: reduced resolution and width, fewer scenes.
scene:
  n_train: 300
  n_val: 20
  n_test: 20
camera:
  width: 160
  height: 120
model:
  width: 0.25
train:
  max_epochs: 20
