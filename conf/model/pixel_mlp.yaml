# The context-free baseline: each output pixel sees only its own 8 input values (1x1 convolutions),
# trained exactly as the FCN (focal loss on proposal pixels, SGD with momentum, batch 5). It cannot see
# any other object, so the FCN's lead over it on scene-dependent proposals is the context gain.
name: pixel_mlp
arch: pixel_mlp
width: 0.25  # unused by this architecture (kept so that model.width overrides apply to every model)
pixel_hidden: 64
blank_depth: false
proposal_pixels: true  # the MLP over proposal pixels only (BatchNorm statistics of proposals, not background)
# Each proposal's IK solution at its pixel, as the default FCN gets it: a function of the proposal and the
# robot alone, so the baseline still sees no other object. Not the path channels, which read the depth image
# along the path (their per-pixel twin is baseline=context_free_path).
ik_channels: true
path_channels: false
