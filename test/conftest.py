"""Test-session set-up: DDS on loopback and a ROS domain of this test process's own.

This runs before any test module imports rclpy; processes the tests start inherit it.
"""

import sys
from pathlib import Path

from tray_transport.ros_env import isolated_ros_environment

isolated_ros_environment()  # ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, a free ROS_DOMAIN_ID

sys.path.insert(0, str(Path(__file__).resolve().parent))
