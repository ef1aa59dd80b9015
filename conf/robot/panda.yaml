name: panda
urdf: franka_panda/panda.urdf  # relative to pybullet_data's folder, or absolute
world_from_base: [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
joint_names: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7]
q_start: [0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398]
tcp_link: panda_hand
hand_from_tcp: [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.1034], [0, 0, 0, 1]]
finger_joints: [panda_finger_joint1, panda_finger_joint2]
finger_opening: 0.08
