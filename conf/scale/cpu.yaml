# @package _global_
# Sized for a 2-core CPU machine: reduced resolution, fewer scenes (and the model files' reduced widths).
scene:
  n_train: 300
  n_val: 20
  n_test: 20
camera:
  width: 160
  height: 120
# model.width: each model file's own (conf/model: fcn_pixel 0.125 since session 20, the seed's vgg16_fcn 0.25);
# scale=paper sets 1.0 for every model
train:
  max_epochs: 20
