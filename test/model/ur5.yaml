# The UR5 (CB-series) from UR's published DH table, for checking this code against the
# ur5_robot.urdf of example-robot-data. Inertias are placeholders: only kinematics is compared.
robot:
  name: ur5
  dh:
    a: [0.0, -0.425, -0.39225, 0.0, 0.0, 0.0]
    d: [0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823]
    alpha: [1.5707963267948966, 0.0, 0.0, 1.5707963267948966, -1.5707963267948966, 0.0]
  position_lower: [-6.283185307179586, -6.283185307179586, -3.141592653589793,
                   -6.283185307179586, -6.283185307179586, -6.283185307179586]
  position_upper: [6.283185307179586, 6.283185307179586, 3.141592653589793,
                   6.283185307179586, 6.283185307179586, 6.283185307179586]
  velocity_limit: [3.15, 3.15, 3.15, 3.2, 3.2, 3.2]
  effort_limit: [150.0, 150.0, 150.0, 28.0, 28.0, 28.0]
  links:
    - {name: shoulder_link, mass: 3.7, com: [0, 0, 0], inertia: [0.01, 0, 0, 0.01, 0, 0.01]}
    - {name: upper_arm_link, mass: 8.393, com: [0, 0, 0], inertia: [0.01, 0, 0, 0.01, 0, 0.01]}
    - {name: forearm_link, mass: 2.275, com: [0, 0, 0], inertia: [0.01, 0, 0, 0.01, 0, 0.01]}
    - {name: wrist_1_link, mass: 1.219, com: [0, 0, 0], inertia: [0.001, 0, 0, 0.001, 0, 0.001]}
    - {name: wrist_2_link, mass: 1.219, com: [0, 0, 0], inertia: [0.001, 0, 0, 0.001, 0, 0.001]}
    - {name: wrist_3_link, mass: 0.1879, com: [0, 0, 0], inertia: [0.0001, 0, 0, 0.0001, 0, 0.0001]}
