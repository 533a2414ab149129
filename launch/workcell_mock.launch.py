"""The whole suite against the mock UR5e driver and its simulated workcell (full ROS 2 installs).

mock_ur5e_driver_node (tray physics, synthetic contact microphone on mock/contact_mic),
mic_capture_node republishing it on audio/contact_mic, slip_detector_node, trainer_node,
planner_node and transport_executor_node (execute_transport: plans, executes through the
driver's FollowJointTrajectory), each with its config/*.yaml. `fast_mode:=true` runs on simulated time.
`namespace:=/cell1` starts the whole cell in that namespace (every name of the cell resolves
under it, e.g. /cell1/plan_transport; /clock and /diagnostics stay global): two cells on one
domain do not cross. `trajectory_topic` is the controller's command topic the driver executes
and the slip detector listens to, `follow_joint_trajectory_action` the controller's action the
driver serves and transport_executor sends its plans to (both relative: in the namespace).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

from launch import LaunchDescription

TRAJECTORY_TOPIC = "scaled_joint_trajectory_controller/joint_trajectory"
FOLLOW_JOINT_TRAJECTORY = "scaled_joint_trajectory_controller/follow_joint_trajectory"


def generate_launch_description():
    config = os.path.join(get_package_share_directory("tray_transport"), "config")
    fast = ParameterValue(LaunchConfiguration("fast_mode"), value_type=bool)
    trajectory_topic = LaunchConfiguration("trajectory_topic")
    action = LaunchConfiguration("follow_joint_trajectory_action")

    def node(executable, name, params_file, **overrides):
        return Node(
            package="tray_transport",
            executable=executable,
            name=name,
            namespace=LaunchConfiguration("namespace"),
            output="screen",
            parameters=[os.path.join(config, params_file), {"use_sim_time": fast, **overrides}],
        )

    return LaunchDescription(
        [
            DeclareLaunchArgument(
                "fast_mode", default_value="false", description="Simulated time, faster than real time"
            ),
            DeclareLaunchArgument("namespace", default_value="", description="Namespace of the cell (empty: the root)"),
            DeclareLaunchArgument(
                "trajectory_topic", default_value=TRAJECTORY_TOPIC, description="The controller's trajectory topic"
            ),
            DeclareLaunchArgument(
                "follow_joint_trajectory_action",
                default_value=FOLLOW_JOINT_TRAJECTORY,
                description="The controller's FollowJointTrajectory action (served by the mock)",
            ),
            Node(
                package="tray_transport",
                executable="mock_ur5e_driver_node",
                name="mock_ur5e_driver",
                namespace=LaunchConfiguration("namespace"),
                output="screen",
                parameters=[
                    os.path.join(config, "mock_ur5e_driver.yaml"),
                    {"fast_mode": fast, "trajectory_topic": trajectory_topic, "follow_joint_trajectory_action": action},
                ],
            ),
            node("mic_capture_node", "mic_capture", "mic_capture.yaml", source="sim"),
            node("slip_detector_node", "slip_detector", "slip_detector.yaml", trajectory_topic=trajectory_topic),
            node("trainer_node", "trainer", "trainer.yaml"),
            node("planner_node", "planner", "planner.yaml"),
            node(
                "transport_executor_node",
                "transport_executor",
                "transport_executor.yaml",
                follow_joint_trajectory_action=action,
            ),
        ]
    )
