# An open box on the table (open on top and on the front, the -x side facing the robot): docs/worlds.md.
defaults:
  - /schema/environment@_here_: box  # its typed schema (pipeline/schema.py)
  - _self_
name: box
table:
  x_range: [0.25, 1.05]
  y_range: [-0.5, 0.5]
  top_z: 0.0
  thickness: 0.05
box:
  x_range: [0.33, 0.69]  # outer footprint; the back wall (+x) faces the camera
  y_range: [-0.24, 0.24]
  floor_thickness: 0.01
  wall_thickness: 0.01
  wall_height: 0.10  # side walls, above the table top
  back_wall_height: 0.05  # low, so the camera (x = 1.35, z = 0.75) sees over it onto ~88% of the floor
workspace:  # the Panda's reach around its shoulder; each object must be at least partly inside
  center: [0.0, 0.0, 0.333]
  radius: 0.8
clearance: 0.005
max_attempts: 300
restarts: 10  # fresh starts of the whole placement before giving up
