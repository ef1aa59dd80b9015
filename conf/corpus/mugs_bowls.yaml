name: mugs_bowls
classes: [mug, bowl]
instances_per_class: 50
test_fraction: 0.2
val_fraction: 0.1  # validation scenes draw from these objects (apart from train and test): calibration on unseen objects
seed: 0
