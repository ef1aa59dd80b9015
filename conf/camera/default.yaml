# OpenCV pinhole camera opposite the robot, looking down onto the table.
width: 160
height: 120
fov_y_deg: 35.0
fx: null  # null: derived from fov_y_deg (square pixels, principal point at the centre)
fy: null
cx: null
cy: null
eye: [1.35, 0.0, 0.75]
target: [0.55, 0.0, 0.0]
up: [0.0, 0.0, 1.0]
