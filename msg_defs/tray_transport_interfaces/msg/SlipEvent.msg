# The onset of an object sliding on the tray, heard by the contact microphone.

# stamp: the /joint_states stamp nearest the onset; frame_id: "base".
std_msgs/Header header

# The audio-derived onset time (ROS time of the first significant spectral rise).
builtin_interfaces/Time onset_time

# The joint state published at header.stamp (UR joint names; rad, rad/s).
sensor_msgs/JointState joint_state

# Linear velocity of the tray origin at the onset, in the `base` frame, m/s.
geometry_msgs/Vector3 tray_linear_velocity

# Linear acceleration of the tray origin at the onset (gravity not included), `base` frame, m/s^2.
geometry_msgs/Vector3 tray_linear_acceleration

# Norms of the two vectors above: m/s and m/s^2.
float64 speed
float64 acceleration

# Detection score of the onset (z-score of the spectral rise over the noise model, dimensionless).
float64 score

# The sliding object: its name, material and static friction coefficient.
string object_name
string material
float64 mu_s

# The friction scale the onset implies (dimensionless): the sliding object's demand ratio
# ||t|| / (mu_s s) at its centroid (s: the inertial acceleration's part along the tray normal,
# t: its tangential part), which is acceleration / (mu_s * 9.81) on a level, non-turning tray.
float64 alpha

# How clear the evidence was, in [0, 1]: a ranking of events, not a probability.
float64 confidence

# Every object on the tray at the onset and its demand ratio there, in the same order (+inf:
# lifted off); object_name is the one with the highest.
string[] object_names
float64[] demand_ratios

# The background the audio was scored against: "motion" (the calibrated model of the tray's
# sound as a function of the robot's motion, for any trajectory) or "rehearsed" (the
# per-trajectory reference of an object-free rehearsal of this very trajectory).
string background
