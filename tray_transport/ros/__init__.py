"""ROS 2 nodes of tray_transport (`<name>_node.py`) and what they share: thin wrappers that
convert messages to the core's types, QoS, the executor runner, the loopback DDS environment,
the driver client, and the node processes started by the command-line tool."""
