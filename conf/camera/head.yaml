# A mobile manipulator's head camera: rigid in the robot's frame (the base is the world origin), above
# and just behind the base, looking down and forward onto the table. With it the pixel says where a
# point is relative to the robot, not relative to the table: on varied_tabletop the table moves.
width: 160
height: 120
fov_y_deg: 40.0
fx: null
fy: null
cx: null
cy: null
eye: [-0.05, 0.0, 1.15]
target: [0.62, 0.0, 0.0]
up: [0.0, 0.0, 1.0]
