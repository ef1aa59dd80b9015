# @package _global_
# The seed's 33-class cluttered row: tabletop, 33 procedural classes (clutter33), ten objects per scene.
# Real 3DNet meshes instead: corpus=3dnet corpus.root=<folder of class folders of .ply> after this experiment.
defaults:
  - override /corpus: clutter33
  - override /environment: tabletop
name: tabletop_3dnet
scene:
  n_objects: 10
