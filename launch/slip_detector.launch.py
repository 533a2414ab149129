"""Launch slip_detector_node with config/slip_detector.yaml (full ROS 2 installs; `launch` is not on PyPI).

`namespace:=/cell1` starts it in that namespace: its relative names resolve there, and the
parameter file (keyed `/**`) applies all the same.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription


def generate_launch_description():
    params = os.path.join(get_package_share_directory("tray_transport"), "config", "slip_detector.yaml")
    return LaunchDescription(
        [
            DeclareLaunchArgument("namespace", default_value="", description="Namespace of the node (empty: the root)"),
            Node(
                package="tray_transport",
                executable="slip_detector_node",
                name="slip_detector",
                namespace=LaunchConfiguration("namespace"),
                parameters=[params],
                output="screen",
            ),
        ]
    )
