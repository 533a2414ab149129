"""The simulated workcell: tray-object physics (and, with later issues, the synthetic contact
microphone) behind the mock driver. Pure Python, no rclpy."""
