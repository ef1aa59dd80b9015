# @package _global_
# The seed's experiment table: `python -m pipeline -m +sweep=paper_table` runs every row with and
# without sensor noise over one shared store (shared artifacts are computed once).
hydra:
  sweeper:
    params:
      +experiment: tabletop_mugs,box_mugs,mixed_mugs,tabletop_mugs_untargeted,tabletop_mugs_blind,tabletop_bottles,tabletop_bottles_anyfree,tabletop_3dnet
      noise: none,kinect
