"""The simulated workcell behind the mock driver: the mock arm, tray-object physics, the
synthetic contact microphone, the MuJoCo cross-check. Pure Python, no rclpy.

Production code does not import it; the mock driver node (ros.mock_ur5e_driver_node) and the
demo's grading against the simulator's truth (apps.demo_protocol) do."""
