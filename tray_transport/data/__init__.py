"""Data on disk: durable JSON-lines logs, rosbag2 recording, the collection grid and its trials.

Imports model, physics and resources; no rclpy."""
