# How far one joint may deviate from its setpoint while (path) or after (goal) a trajectory runs.
# The fields are those of control_msgs/msg/JointTolerance in ROS 2 Jazzy, in the same order.
# Each bound: 0 keeps the action server's default, -1 removes the bound, > 0 replaces it.

# The joint's name, as in the trajectory's joint_names.
string name

# Position bound: rad for a revolute or continuous joint, m for a prismatic one.
float64 position

# Velocity bound: rad/s or m/s.
float64 velocity

# Acceleration bound: rad/s^2 or m/s^2.
float64 acceleration
