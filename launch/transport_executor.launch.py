"""Launch transport_executor_node with config/transport_executor.yaml (full ROS 2 installs; `launch` is not on PyPI).

`namespace:=/cell1` starts it in that namespace: it serves /cell1/execute_transport and uses the
cell's plan_transport, joint_states and controller action; the parameter file (keyed `/**`)
applies all the same. `follow_joint_trajectory_action` names the controller's action (relative).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription

FOLLOW_JOINT_TRAJECTORY = "scaled_joint_trajectory_controller/follow_joint_trajectory"


def generate_launch_description():
    params = os.path.join(get_package_share_directory("tray_transport"), "config", "transport_executor.yaml")
    return LaunchDescription(
        [
            DeclareLaunchArgument("namespace", default_value="", description="Namespace of the node (empty: the root)"),
            DeclareLaunchArgument(
                "follow_joint_trajectory_action",
                default_value=FOLLOW_JOINT_TRAJECTORY,
                description="The controller's FollowJointTrajectory action",
            ),
            Node(
                package="tray_transport",
                executable="transport_executor_node",
                name="transport_executor",
                namespace=LaunchConfiguration("namespace"),
                parameters=[
                    params,
                    {"follow_joint_trajectory_action": LaunchConfiguration("follow_joint_trajectory_action")},
                ],
                output="screen",
            ),
        ]
    )
