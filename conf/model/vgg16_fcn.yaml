name: vgg16_fcn
arch: vgg16_fcn  # vgg16_fcn | pixel_mlp (the context-free baseline: 1x1 convolutions only)
width: 0.25  # 1.0 = VGG16's 64..512 channels; the seed's model keeps 0.25 at scale=cpu: at 0.125 it loses 1.0 point
#              overall and 11 on the scene-dependent proposals (docs/experiments.md, session 20)
pixel_path: false  # the seed's FCN-8s; true: a per-pixel path from the inputs joined with the FCN's context
blank_depth: false  # baseline: train and evaluate with the depth channel zeroed
ik_channels: false  # the seed's 8 input channels
path_channels: false
