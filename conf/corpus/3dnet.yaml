# 3DNet-style folders on disk: corpus.root=<folder>/<class>/*.ply (class = folder name, z-up).
name: 3dnet
root: null  # required
classes: null  # null: every class folder under root
instances_per_class: null  # null: every usable file of each class
test_fraction: 0.2
val_fraction: 0.1  # validation scenes draw from these objects (apart from train and test): calibration on unseen objects
seed: 0
skip_bad: false
target_size: [0.05, 0.075]
scale_mode: min_width
up_axis: z
non_watertight: hull
