# @package _global_
# The seed's 33-class cluttered row: tabletop, 33 procedural classes (clutter33), ten objects per scene.
# Real 3DNet meshes instead: corpus=3dnet corpus.root=<folder of class folders of .ply> after this experiment.
defaults:
  - override /corpus: clutter33
  - override /environment: tabletop
name: tabletop_3dnet
scene:
  n_objects: 10
loss:
  # 17% of its labels are reachable: at the default 0.25 the focal loss leans the model to "unreachable" at
  # p = 0.5 (session 9: recall 39.1 at 0.25, 66.9 at 0.5, AUROC 93.6 / 93.9; docs/experiments.md)
  alpha: 0.5
