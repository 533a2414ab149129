"""mock_ur5e_driver_node as robot_state_publisher: the URDF and the fixed frames latched, the arm's frames on tf
stamped with its joint states, all in the node's namespace; the tree read back gives the tray where the kinematics
put it for the published joint positions."""

import numpy as np
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

from helpers.ros import NodeProcess, Topic
from helpers.tf import pose_in
from tray_transport.model.description import RobotConfig, urdf_xml
from tray_transport.model.robot import TrayRobot
from tray_transport.ros.conversions import time_to_nanoseconds

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
START = [0.3, -1.2, 1.0, -0.5, 0.4, 0.2]  # rad: not the default start, so nothing can come from a constant


def test_description_and_tf_of_the_arm_from_its_joint_states(ros_node):
    driver = NodeProcess.module(
        "tray_transport.ros.mock_ur5e_driver_node",
        "--ros-args",
        "-r",
        "__ns:=/rsp",
        "-p",
        "simulate_workcell:=false",
        "-p",
        f"initial_positions:={START}",
    )
    try:
        driver.wait_for_line("mock ur5e driver up", timeout=30)
        # Subscribed after the driver is up: the latched topics reach a late joiner.
        description = Topic(ros_node, String, "/rsp/robot_description", LATCHED)
        static = Topic(ros_node, TFMessage, "/rsp/tf_static", LATCHED)
        moving = Topic(ros_node, TFMessage, "/rsp/tf", RELIABLE)
        states = Topic(ros_node, JointState, "/rsp/joint_states", RELIABLE)
        description.wait_for(lambda: description.messages and static.messages and len(moving.messages) >= 10)
    finally:
        assert driver.stop() == 0
    assert description.messages[0].data == urdf_xml(RobotConfig.load())
    fixed = static.messages[0].transforms
    assert {("base_link", "base"), ("flange", "tool0"), ("tool0", "tray_base"), ("tray_base", "tray")} <= {
        (t.header.frame_id, t.child_frame_id) for t in fixed
    }
    # tf comes at its rate, not at the joint states' 500 Hz, each stamped with a joint state it was computed from.
    assert len(moving.messages) < len(states.messages) / 3
    positions_at = {time_to_nanoseconds(s.header.stamp): np.array(s.position) for s in states.messages}
    robot = TrayRobot()
    compared = 0
    for message in moving.messages:
        stamps = {time_to_nanoseconds(t.header.stamp) for t in message.transforms}
        assert len(stamps) == 1 and len(message.transforms) == 6
        (stamp,) = stamps
        if stamp not in positions_at:  # published before the test's subscription to joint_states matched
            continue
        tray_in_base_link = pose_in(fixed + list(message.transforms), "base_link", "tray")
        np.testing.assert_allclose(tray_in_base_link, robot.tray_pose(positions_at[stamp], "base_link"), atol=1e-9)
        compared += 1
    assert compared >= 5
    np.testing.assert_allclose(next(iter(positions_at.values())), START, atol=1e-12)
