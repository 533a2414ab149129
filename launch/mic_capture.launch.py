"""Launch mic_capture_node with config/mic_capture.yaml (full ROS 2 installs; `launch` is not on PyPI)."""

import os

from ament_index_python.packages import get_package_share_directory
from launch_ros.actions import Node

from launch import LaunchDescription


def generate_launch_description():
    params = os.path.join(get_package_share_directory("tray_transport"), "config", "mic_capture.yaml")
    return LaunchDescription(
        [
            Node(
                package="tray_transport",
                executable="mic_capture_node",
                name="mic_capture",
                parameters=[params],
                output="screen",
            )
        ]
    )
