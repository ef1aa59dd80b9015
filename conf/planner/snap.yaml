name: snap  # straight line in joint space from q_start, collision-checked along the path
max_joint_step: 0.05  # radians between waypoints
