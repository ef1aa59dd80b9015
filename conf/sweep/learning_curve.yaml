# @package _global_
# The seed's hypothesis that more data helps: `python -m pipeline -m +sweep=learning_curve` trains the
# full model and its blanked baseline on 75 ... 1200 training scenes (the same validation and test scenes:
# their indices follow n_train, so each size has its own validation scenes, from the val object pool).
# `python -m pipeline.report <multirun folder>` draws the curve.
hydra:
  sweeper:
    params:
      +experiment: tabletop_mugs
      scene.n_train: 75,150,300,600,1200
      baseline: none,blind
