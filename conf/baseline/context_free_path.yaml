# @package _global_
# Baseline: the context-free model (1x1 convolutions) given the path channels as well. The path channels read
# the depth image along each goal's straight path, so this model sees the scene through a hand-made feature:
# the full model's lead over it is what the FCN's own context adds beyond that feature.
baseline: context_free_path
defaults:
  - override /model: pixel_mlp
model:
  path_channels: true
  path_clearance: true  # as the default model reads them (conf/model/fcn_pixel.yaml)
  path_samples: 32
