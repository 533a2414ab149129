# What rests on the tray now, for the slip detector (which object an onset is attributed to,
# with its material and mu_s) and for recordings. Published on the latched `tray_objects`
# topic (reliable, transient local, depth 1) whenever the objects change: a node that starts
# later receives the current set at once.

# stamp: when the objects were placed (or the tray was cleared); frame_id: "tray", the frame of
# every centroid below.
std_msgs/Header header

# The objects, each with its name (unique in the list), material, centroid (tray frame, m),
# mass (kg) and static friction coefficient mu_s (dimensionless). Empty: the tray is empty.
TransportObject[] objects
