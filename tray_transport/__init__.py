"""tray_transport: fast non-prehensile transport on a UR5e tray, with friction heard by a
contact microphone (Mao, Duisterhof, Lee, Ichnowski: "Hearing the Slide").

The package's folders are its rooms: the core (model, physics, planning, hearing, learning,
data; sim, the simulated workcell) imports no rclpy; the ROS 2 nodes live in tray_transport.ros,
the applications over them (the command-line tool, the demo, the collection) in tray_transport.apps.
"""

__version__ = "0.1.0"
