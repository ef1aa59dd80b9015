# 33 procedural classes (components/corpus/shapes.py: CLUTTER33), the stand-in for the seed's 3DNet set.
# classes: null = all 33; instance-level split; sampling is uniform over classes.
name: clutter33
classes: null
instances_per_class: 20
test_fraction: 0.2
val_fraction: 0.1  # validation scenes draw from these objects (apart from train and test): calibration on unseen objects
seed: 0
