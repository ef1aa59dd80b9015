defaults:
  - /schema/environment@_here_: tabletop  # its typed schema (pipeline/schema.py)
  - _self_
name: tabletop
table:
  x_range: [0.25, 1.05]
  y_range: [-0.5, 0.5]
  top_z: 0.0
  thickness: 0.05
placement:
  x_range: [0.3, 0.8]
  y_range: [-0.3, 0.3]
workspace:  # the Panda's reach around its shoulder; each object must be at least partly inside
  center: [0.0, 0.0, 0.333]
  radius: 0.8
max_attempts: 200
