"""Launch trainer_node with config/trainer.yaml (full ROS 2 installs)."""

import os

from ament_index_python.packages import get_package_share_directory
from launch_ros.actions import Node

from launch import LaunchDescription


def generate_launch_description():
    params = os.path.join(get_package_share_directory("tray_transport"), "config", "trainer.yaml")
    return LaunchDescription(
        [
            Node(
                package="tray_transport",
                executable="trainer_node",
                name="trainer",
                parameters=[params],
                output="screen",
            )
        ]
    )
