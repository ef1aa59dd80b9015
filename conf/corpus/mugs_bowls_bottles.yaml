# Mugs, bowls and procedural bottles (body 7.5-9.5 cm, shoulder, 2-3 cm neck): docs/worlds.md.
name: mugs_bowls_bottles
classes: [mug, bowl, bottle]
instances_per_class: 50
test_fraction: 0.2
val_fraction: 0.1  # validation scenes draw from these objects (apart from train and test): calibration on unseen objects
seed: 0
