# @package _global_
# The seed's experiment table: `python -m pipeline -m +sweep=paper_table` runs every row with and
# without sensor noise, each with its baselines (context-free: 1x1 convolutions only; context_free_path: the
# same given the path channels; blind: depth zeroed), over one shared store: the labels are computed once per
# row and noise, and the baselines retrain only. The report's verdicts need the baselines (docs/results.md).
hydra:
  sweeper:
    params:
      +experiment: tabletop_mugs,box_mugs,mixed_mugs,tabletop_mugs_untargeted,tabletop_bottles,tabletop_bottles_anyfree,tabletop_3dnet
      noise: none,kinect
      baseline: none,context_free,context_free_path,blind
