"""Launch slip_detector_node with config/slip_detector.yaml (full ROS 2 installs)."""

import os

from ament_index_python.packages import get_package_share_directory
from launch_ros.actions import Node

from launch import LaunchDescription


def generate_launch_description():
    params = os.path.join(get_package_share_directory("tray_transport"), "config", "slip_detector.yaml")
    return LaunchDescription(
        [
            Node(
                package="tray_transport",
                executable="slip_detector_node",
                name="slip_detector",
                parameters=[params],
                output="screen",
            )
        ]
    )
