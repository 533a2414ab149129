"""ROS 2 nodes of tray_transport: thin wrappers that convert messages to the core's types."""
