# @package _global_
# The cpu scale with 12 training epochs instead of 20: the main job's (tabletop_mugs) default. On its
# scenes, three seeds each, 12 epochs score as 20 do within the seeds' spread (accuracy -0.2 points on
# average, AUROC equal; docs/experiments.md, session 8) and save 40% of the training. `scale=cpu` on the
# command line gives 20 epochs; `scale=paper` its own 30.
defaults:
  - cpu
train:
  max_epochs: 12
