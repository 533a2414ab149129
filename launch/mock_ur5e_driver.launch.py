"""Launch the mock UR5e driver with its parameters (full ROS 2 installs; `launch` is not on PyPI)."""

import os

from ament_index_python.packages import get_package_share_directory
from launch_ros.actions import Node

from launch import LaunchDescription


def generate_launch_description():
    params = os.path.join(get_package_share_directory("tray_transport"), "config", "mock_ur5e_driver.yaml")
    return LaunchDescription(
        [
            Node(
                package="tray_transport",
                executable="mock_ur5e_driver_node",
                name="mock_ur5e_driver",
                parameters=[params],
                output="screen",
            )
        ]
    )
