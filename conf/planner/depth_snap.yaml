defaults:
  - /schema/planner@_here_: depth_snap  # its typed schema (pipeline/schema.py)
  - _self_
name: depth_snap  # the snap path against the scene as the depth image shows it: needs no meshes
max_joint_step: 0.05  # radians between waypoints
thickness: 0.03  # metres of occupied space behind each visible surface
voxel: 0.005  # occupancy grid spacing (metres)
pad: 0.1  # grid margin around the back-projected points
