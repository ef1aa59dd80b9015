defaults:
  - /schema/collision@_here_: exact  # its typed schema (pipeline/schema.py)
  - _self_
name: exact  # FCL on the meshes
