backend: pybullet  # pybullet (TinyRenderer) | raycast (embree)
near: 0.05
far: 4.0
