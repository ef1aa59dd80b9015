# ShapeNetCore.v2 on disk: corpus.root=<folder>/<synset>/<model_id>/models/model_normalized.obj (y-up).
# classes: names (mug, bowl, bottle, ...: components/corpus/loaders.py SHAPENET_SYNSETS) or synset ids.
name: shapenet
root: null  # required
classes: [mug, bowl, bottle]
instances_per_class: null  # null: every usable model of each class
test_fraction: 0.2
val_fraction: 0.1  # validation scenes draw from these objects (apart from train and test): calibration on unseen objects
seed: 0
skip_bad: false  # true: skip unreadable / empty / degenerate files with a warning (Corpus.skipped)
target_size: [0.05, 0.075]  # metres: the scale_mode size of each mesh, drawn per file by a hash
scale_mode: min_width  # min_width (footprint's smallest width) | diameter | height
up_axis: y
non_watertight: hull  # hull: still open after repair -> convex hull | keep
