backend: raycast
near: 0.05
far: 4.0
