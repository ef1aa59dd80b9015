defaults:
  - /schema/collision@_here_: fast  # its typed schema (pipeline/schema.py)
  - _self_
name: fast  # spheres (fitted to the links' hulls) vs a distance field of the scene, FCL behind it: labels equal exact's
protrusion: 0.02  # metres a link's spheres may reach outside its collision hull (at most)
protrusion_fraction: 0.3  # ... and at most this share of the link's smallest extent (thin fingers)
sphere_spacing: 0.004  # verification grid of the sphere fit (finer on thin links)
sdf_spacing: 0.015  # distance grid spacing (metres); speed only: the labels do not depend on it (docs/benchmarks.md)
sdf_pad: 0.1  # grid margin around the environment's box
sdf_band: 0.05  # non-convex meshes: surface distances within this of their box (farther: box distance)
sample_edge: 0.005  # surface samples dense to this (the distance bound subtracts it); speed only, as sdf_spacing
margin: 0.0001  # clearance required on top (absorbs float32 FK differences)
chunk: 32768  # configurations per broad-phase batch (bounds memory)
pair_table_step: 0.05  # radians between nodes of the joint-space tables of self pairs with <= 2 joints between them
prune_broad_phase: 0  # 1: spheres in front of FCL for the gripper at grasp poses too (slower on CPU: most go to FCL)
