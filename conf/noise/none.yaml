defaults:
  - /schema/noise@_here_: none  # its typed schema (pipeline/schema.py)
  - _self_
name: none
