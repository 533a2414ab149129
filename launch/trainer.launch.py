"""Launch trainer_node (full ROS 2 installs)."""

from launch import LaunchDescription
from launch_ros.actions import Node


def generate_launch_description():
    return LaunchDescription(
        [Node(package="tray_transport", executable="trainer_node", name="trainer", output="screen")]
    )
