# The union of the tabletop and box scene sets: scene.n_train / scene.n_test scenes of each part.
# Each part's scenes have exactly the keys of a single-environment run, so they are shared.
defaults:
  - /schema/environment@_here_: mixed  # its typed schema (pipeline/schema.py)
  - tabletop@parts.tabletop
  - box@parts.box
  - _self_
name: mixed
