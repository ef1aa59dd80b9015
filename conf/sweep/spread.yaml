# @package _global_
# Run-to-run spread of one row: `python -m pipeline -m +sweep=spread +experiment=varied_tabletop` trains the
# full model and its baselines again from two more initialisations and batch orders (+train.replicate;
# the first run is the row itself, without the key). Same scenes and labels: only training recomputes.
# `python -m pipeline.report <the row's run and this multirun folder>` shows the spread table.
hydra:
  sweeper:
    params:
      baseline: none,context_free,context_free_path,blind
      +train.replicate: 1,2
