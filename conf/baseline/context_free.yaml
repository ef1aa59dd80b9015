# @package _global_
# Baseline: the same 8 inputs read at the proposal's own pixel only (1x1 convolutions), trained the same
# way; it cannot see any other object, so the full model's lead over it on scene-dependent proposals is
# the context gain.
baseline: context_free
defaults:
  - override /model: pixel_mlp
