# Simulation ground truth of the objects on the tray (mock_ur5e_driver_node, /mock/...).

# stamp: the simulation time these values refer to; frame_id: "tray".
std_msgs/Header header

# One entry per object, in the order they were set.
string[] names

# Centroid positions in the tray plane (tray frame, z = centroid height), m.
geometry_msgs/Point[] positions

# Displacement since the objects were set (norm in the tray plane), mm.
float64[] displacement_mm

# Whether each object is sliding now, and whether it has left the tray.
bool[] sliding
bool[] fell_off

# Number of slip onsets of each object since it was set.
uint32[] slip_count
