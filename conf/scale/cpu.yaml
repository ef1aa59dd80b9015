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
  # 0.125 of VGG16's channels since session 20: as accurate as 0.25 on tabletop_mugs (two replicates) and
  # varied_tabletop at 300 and 1,200 scenes, in half the training time (docs/experiments.md, session 20); the
  # seed's model (model=vgg16_fcn) was not measured at this width: model.width=0.25 gives the old networks
  width: 0.125
train:
  max_epochs: 20
