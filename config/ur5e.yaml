# UR5e with a round tray: the robot description that tray_transport builds its URDF
# (config/ur5e_tray.urdf, via `tray-transport urdf`), Pinocchio model and analytic IK from.
#
# Kinematics: UR's published DH table (standard DH, chain from `base` to `tool0`).
# Limits, masses, centres of mass and inertia tensors: ur_description config/ur5e
# (joint_limits.yaml, physical_parameters.yaml). Centres of mass and inertias are in the
# ur_description link frames, which coincide with the DH frames.
robot:
  name: ur5e
  joint_names: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint,
                wrist_1_joint, wrist_2_joint, wrist_3_joint]
  dh:
    a: [0.0, -0.425, -0.3922, 0.0, 0.0, 0.0]            # m
    d: [0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996]       # m
    alpha: [1.5707963267948966, 0.0, 0.0, 1.5707963267948966, -1.5707963267948966, 0.0]  # rad
  position_lower: [-6.283185307179586, -6.283185307179586, -3.141592653589793,
                   -6.283185307179586, -6.283185307179586, -6.283185307179586]  # rad
  position_upper: [6.283185307179586, 6.283185307179586, 3.141592653589793,
                   6.283185307179586, 6.283185307179586, 6.283185307179586]     # rad
  velocity_limit: [3.141592653589793, 3.141592653589793, 3.141592653589793,
                   3.141592653589793, 3.141592653589793, 3.141592653589793]     # rad/s
  effort_limit: [150.0, 150.0, 150.0, 28.0, 28.0, 28.0]                           # N m
  # One entry per moving link, in chain order. com in m, inertia [ixx, ixy, ixz, iyy, iyz, izz]
  # in kg m^2 about the com, in axes turned by inertia_rpy (rad) from the link frame.
  links:
    - {name: shoulder_link, mass: 3.761, com: [0.0, -0.00193, -0.02561],
       inertia_rpy: [1.5707963267948966, 0.0, 0.0],
       inertia: [0.00700210, 0.00000073, -0.00001053, 0.00648091, 0.00049994, 0.00657286]}
    - {name: upper_arm_link, mass: 8.058, com: [-0.2125, 0.0, 0.11336],
       inertia_rpy: [0.0, 0.0, 0.0],
       inertia: [0.01505885, -0.00005400, 0.00000563, 0.33388086, -0.00000181, 0.33247207]}
    - {name: forearm_link, mass: 2.846, com: [-0.2422, 0.0, 0.0265],
       inertia_rpy: [0.0, 0.0, 0.0],
       inertia: [0.00399632, -0.00001365, 0.00137272, 0.07879254, -0.00000660, 0.07848510]}
    - {name: wrist_1_link, mass: 1.37, com: [0.0, -0.01634, -0.0018],
       inertia_rpy: [1.5707963267948966, 0.0, 0.0],
       inertia: [0.00165491, -0.00000282, -0.00000438, 0.00135962, 0.00010157, 0.00126279]}
    - {name: wrist_2_link, mass: 1.3, com: [0.0, 0.01634, -0.0018],
       inertia_rpy: [-1.5707963267948966, 0.0, 0.0],
       inertia: [0.00135617, -0.00000274, 0.00000444, 0.00127827, -0.00005048, 0.00096614]}
    - {name: wrist_3_link, mass: 0.365, com: [0.0, 0.0, -0.001159],
       inertia_rpy: [0.0, 0.0, 0.0],
       inertia: [0.00018694, 0.00000006, -0.00000017, 0.00018908, -0.00000092, 0.00025756]}

# The round tray on the flange. Link `tray_base` sits on tool0 `mount_offset` out along
# tool0's z (the adapter plate); link `tray` is the centre of the tray's top surface,
# `thickness` further out, with z along the outward normal (parallel to tool0's z).
tray:
  diameter: 0.30       # m
  thickness: 0.006     # m
  mount_offset: 0.02   # m, tool0 to the tray's bottom surface
  mass: 0.40           # kg, a uniform disc
