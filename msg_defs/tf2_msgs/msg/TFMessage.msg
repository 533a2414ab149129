# A batch of transforms, as published on /tf (dynamic, volatile) and /tf_static (static,
# transient local). The field is that of tf2_msgs/msg/TFMessage in ROS 2 Jazzy.

# Each: header.frame_id the parent frame, child_frame_id the child, header.stamp the time the
# transform holds at (any time for /tf_static); translation in m, rotation a unit quaternion.
geometry_msgs/TransformStamped[] transforms
