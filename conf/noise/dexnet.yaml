# Dex-Net 2.0 / gqcnn training noise; see docs/noise.md.
defaults:
  - /schema/noise@_here_: dexnet  # its typed schema (pipeline/schema.py)
  - _self_
name: dexnet
gamma_shape: 1000.0  # per image: depth *= alpha, alpha ~ Gamma(k = 1000, theta = 1/1000)
gamma_scale: 0.001
gp_rate: 0.5         # probability that an image gets the correlated noise
gp_sigma_m: 0.005    # N(0, 5 mm) on the coarse grid
gp_downscale: 4      # grid = ceil(H / 4) x ceil(W / 4)
gp_order: 3          # spline order of the upsampling (3: bicubic)
