name: vgg16_fcn
width: 0.25  # 1.0 = VGG16's 64..512 channels
blank_depth: false  # baseline: train and evaluate with the depth channel zeroed
