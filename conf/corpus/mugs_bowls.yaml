name: mugs_bowls
classes: [mug, bowl]
instances_per_class: 50
test_fraction: 0.2
seed: 0
