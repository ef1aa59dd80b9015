# Structured-light (Kinect) noise after Handa et al. 2014 (simkinect); see docs/noise.md.
defaults:
  - /schema/noise@_here_: kinect  # its typed schema (pipeline/schema.py)
  - _self_
name: kinect
shift_std_px: 0.5            # pixel shifts ~ N(0, 0.5 px) per axis, bilinear resampling
focal_px: 480.0              # disparity focal length at reference_width_px
scale_focal_with_width: true # f = focal_px * width / reference_width_px (false: focal_px at any width)
reference_width_px: 640
baseline_m: 0.075
disparity_step_px: 0.125     # disparity quantised to 1/8 px
dot_density: 0.2             # fixed pseudo-random dot pattern (share of dot pixels)
pattern_seed: 0              # the pattern is the same for every scene
window_px: 9                 # 9x9 invalidation window
min_valid_fraction: 0.8333333333333334  # 1 / 1.2 of the window's dots must have a return / be inliers
inlier_distance_px: 0.1      # |d - window mean| * 1 / (1.2 r)^2 below this: an inlier
inlier_radius_scale: 1.2
fill_radius_px: 3.0          # kept dots fill the pixels within this radius (nearest dot wins)
banding_constant_cm: 35130.0 # z_cm' = C / round(C / round(z_cm) + N(0,1) * std + offset)
banding_noise_std: 0.16666666666666666  # 1 / 6
banding_offset: 0.5
sensor_width_px: 640         # the sensor's own width: the model runs at 640x480 and each 160x120 pixel takes its 4x4 block's median (0: the model at the image's size)
