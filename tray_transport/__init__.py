"""tray_transport: fast non-prehensile transport on a UR5e tray, with friction heard by a
contact microphone (Mao, Duisterhof, Lee, Ichnowski: "Hearing the Slide").

The core modules (description, robot, friction, trajectory, ...) import no rclpy; the ROS 2
nodes live in tray_transport.nodes.
"""

__version__ = "0.1.0"
