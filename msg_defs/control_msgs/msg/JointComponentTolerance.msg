# A tolerance on one component of a joint with several degrees of freedom (planar or floating),
# whose error cannot be a single number. The fields and constants are those of
# control_msgs/msg/JointComponentTolerance in ROS 2 Jazzy, in the same order.

# Which component the bounds apply to: one translation axis (m, m/s, m/s^2; Z_AXIS only for a
# floating joint), the Euclidean translation (m, m/s, m/s^2), or the rotation, measured on the
# difference of the quaternions (rad, rad/s, rad/s^2).
uint16 X_AXIS=1
uint16 Y_AXIS=2
uint16 Z_AXIS=3
uint16 TRANSLATION=4
uint16 ROTATION=5

# The joint's name, as in the trajectory's multi_dof joint names.
string joint_name

# One of the constants above.
uint16 component

# Bounds in the component's units; 0 keeps the server's default, -1 removes the bound.
float64 position
float64 velocity
float64 acceleration
