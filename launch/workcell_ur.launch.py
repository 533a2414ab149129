"""The suite against a real UR5e through ur_robot_driver (full ROS 2 installs).

Starts ur_robot_driver's ur_control.launch.py (unless `launch_driver:=false`, for a driver
started elsewhere) and the suite: mic_capture_node on the contact microphone's sound device,
slip_detector_node, trainer_node and planner_node, each with its config/*.yaml. Their names
are relative: they listen to joint_states and to `trajectory_topic` (default
scaled_joint_trajectory_controller/joint_trajectory, as ur_robot_driver serves them; give
another controller's, e.g. joint_trajectory_controller/joint_trajectory) in `namespace`.
ur_control.launch.py is started in the root namespace (its controller spawners address
/controller_manager); for a cell under `namespace:=/cell1`, start the driver in /cell1
elsewhere and pass `launch_driver:=false`. Plans from plan_transport are sent to the
controller by the caller (the planner only plans), or planned and executed through the
controller's FollowJointTrajectory (`follow_joint_trajectory_action`) by transport_executor_node,
which serves execute_transport.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription
from launch.conditions import IfCondition
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription

TRAJECTORY_TOPIC = "scaled_joint_trajectory_controller/joint_trajectory"
FOLLOW_JOINT_TRAJECTORY = "scaled_joint_trajectory_controller/follow_joint_trajectory"


def generate_launch_description():
    config = os.path.join(get_package_share_directory("tray_transport"), "config")

    def node(executable, name, params_file, **overrides):
        return Node(
            package="tray_transport",
            executable=executable,
            name=name,
            namespace=LaunchConfiguration("namespace"),
            output="screen",
            parameters=[os.path.join(config, params_file), overrides],
        )

    ur_control = IncludeLaunchDescription(
        PythonLaunchDescriptionSource(
            os.path.join(get_package_share_directory("ur_robot_driver"), "launch", "ur_control.launch.py")
        ),
        launch_arguments={
            "ur_type": LaunchConfiguration("ur_type"),
            "robot_ip": LaunchConfiguration("robot_ip"),
        }.items(),
        condition=IfCondition(LaunchConfiguration("launch_driver")),
    )
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                "robot_ip", default_value="192.168.56.101", description="The UR controller's address"
            ),
            DeclareLaunchArgument("ur_type", default_value="ur5e"),
            DeclareLaunchArgument("launch_driver", default_value="true", description="Start ur_robot_driver here"),
            DeclareLaunchArgument(
                "mic_device", default_value="", description="Sound device name or index (empty: default)"
            ),
            DeclareLaunchArgument(
                "namespace", default_value="", description="Namespace of the suite's nodes (empty: the root)"
            ),
            DeclareLaunchArgument(
                "trajectory_topic",
                default_value=TRAJECTORY_TOPIC,
                description="The controller's trajectory topic (relative: in the namespace)",
            ),
            DeclareLaunchArgument(
                "follow_joint_trajectory_action",
                default_value=FOLLOW_JOINT_TRAJECTORY,
                description="The controller's FollowJointTrajectory action (relative: in the namespace)",
            ),
            ur_control,
            node(
                "mic_capture_node",
                "mic_capture",
                "mic_capture.yaml",
                source="device",
                device=LaunchConfiguration("mic_device"),
            ),
            node(
                "slip_detector_node",
                "slip_detector",
                "slip_detector.yaml",
                trajectory_topic=LaunchConfiguration("trajectory_topic"),
            ),
            node("trainer_node", "trainer", "trainer.yaml"),
            node("planner_node", "planner", "planner.yaml"),
            node(
                "transport_executor_node",
                "transport_executor",
                "transport_executor.yaml",
                follow_joint_trajectory_action=LaunchConfiguration("follow_joint_trajectory_action"),
            ),
        ]
    )
