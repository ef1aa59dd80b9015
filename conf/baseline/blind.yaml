# @package _global_
# Baseline: the same model with the depth channel zeroed in training and evaluation (does the image matter?).
# The proposal channels stay, and they outline every object: this is not a context-free baseline.
baseline: blind
model:
  blank_depth: true
