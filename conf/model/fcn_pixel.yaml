# The VGG16-FCN with a per-pixel path: the proposal's own values through 1x1 convolutions, joined by a
# 1x1 head with a 16-channel context upsampled by the FCN-8s decoder.
name: fcn_pixel
arch: vgg16_fcn
# 0.125 of VGG16's channels since session 20 (0.25 before): as accurate as 0.25 on tabletop_mugs (two replicates)
# and varied_tabletop at 300 and 1,200 scenes, in half the training time (docs/experiments.md, session 20)
width: 0.125
pixel_path: true
context_channels: 16
pixel_hidden: 64
blank_depth: false
proposal_pixels: true  # the pixel path and head over proposal pixels only (their BatchNorms too)
# Inputs beyond the seed's 8 channels (the default since session 15; docs/experiments.md, sessions 13-14):
# each proposal's IK solution (J joint channels and a solved flag at its pixel) and the path channels (the
# straight joint-space path's robot spheres against the depth image, per quarter of the path). Both false:
# the seed's 8 channels.
ik_channels: true
path_channels: true  # needs ik_channels (the path ends in each goal's IK solution)
# Beside the path channels' gap along the camera ray and shell share, each quarter's smallest 3D clearance of
# the robot's spheres from the visible surfaces (4 more channels; the default since session 17,
# docs/experiments.md). false: the 8 path channels of sessions 14-16. Read only with path_channels.
path_clearance: true
# Configurations along each path that the path channels read (a multiple of 4; 8 before session 27): 32 puts a
# sample every ~3% of the path, so that an obstacle the arm sweeps through between two samples is seen. On
# varied_tabletop at 600 scenes it lifts the full model from 94.1 / 92.2 to 95.5 / 94.6 (overall /
# scene-dependent), tabletop_mugs by 0.4; the path stage takes 0.34 s a main-job scene instead of 0.13
# (docs/experiments.md and docs/benchmarks.md, session 27).
path_samples: 32
# Each proposal's context (the FCN's 16 channels at its pixel) zeroed with this chance in training, so that the
# head cannot lean on the context where the proposal's own values decide (the default since session 23): level
# overall and higher on the scene-dependent proposals on every row measured, e.g. tabletop_mugs with Kinect
# noise 81.1 / 84.5 -> 85.8 / 87.3, tabletop_bottles with Kinect noise 70.0 / 70.6 -> 76.5 / 73.5, two
# replicates each (docs/experiments.md, sessions 22-23). 0: no dropout (the default model of sessions 20-22).
context_dropout: 0.5
# Option, off unless set on the command line (docs/experiments.md, session 22): model.crop_size=20 (each
# proposal's depth patch on the gripper's axes, through a small CNN into the head).
# Option, off unless set on the command line (docs/experiments.md, session 24): model.path_points=true (the path
# channels' fourth group, the pixels where each quarter's arm and hand spheres come nearest the surfaces, and the
# FCN's context read there; level with the default on tabletop_mugs and varied_tabletop).
