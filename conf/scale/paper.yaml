# @package _global_
# The seed's protocol: 1500 train / 20 test scenes at 640x480, full-width VGG16 (for a GPU).
scene:
  n_train: 1500
  n_val: 20
  n_test: 20
camera:
  width: 640
  height: 480
model:
  width: 1.0
train:
  max_epochs: 30
