"""A trajectory sent through the controller's FollowJointTrajectory action is seen by the detector only when
its sender announces it on `slip_detector/executions`: such a trajectory is listened to as one on the
controller's topic is, and a bad one is ignored the same way (counted on /diagnostics, the node running).
"""

import threading
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from helpers.ros import NodeProcess, Topic, last_counters
from tray_transport.model.description import PAPER_START_POSITIONS, UR_JOINT_NAMES
from tray_transport.model.trajectory import minimum_jerk
from tray_transport.ros.conversions import nanoseconds_to_time, trajectory_to_msg

ANNOUNCED = "/slip_detector/executions"
CONTROLLER_TOPIC = "/scaled_joint_trajectory_controller/joint_trajectory"


@pytest.fixture(scope="module")
def detector(tmp_path_factory):
    process = NodeProcess.module(
        "tray_transport.ros.slip_detector_node",
        "--ros-args",
        "-p",
        "audio_topic:=/test/executions_mic",
        "-p",
        f"data_dir:={tmp_path_factory.mktemp('executions')}",
        "-p",
        "report_period:=0.3",
    )
    process.wait_for_line("slip detector up", timeout=60)
    yield process
    assert process.stop() == 0


def publisher(node, kind, topic):
    pub = node.create_publisher(kind, topic, QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    deadline = time.monotonic() + 30
    while pub.get_subscription_count() == 0:
        assert time.monotonic() < deadline, f"nobody subscribes to {topic}"
        time.sleep(0.02)
    return pub


def test_an_announced_trajectory_is_listened_to_as_one_on_the_controllers_topic(ros_node, detector):
    diagnostics = Topic(ros_node, DiagnosticArray, "/diagnostics", 10)
    try:
        diagnostics.wait_for(lambda: last_counters(diagnostics, "slip_detector"), about=lambda: "no report")
        states = publisher(ros_node, JointState, "/joint_states")
        announced = publisher(ros_node, JointTrajectory, ANNOUNCED)
        controller = publisher(ros_node, JointTrajectory, CONTROLLER_TOPIC)
        move = minimum_jerk(UR_JOINT_NAMES, PAPER_START_POSITIONS, [p + 0.05 for p in PAPER_START_POSITIONS], 0.5, 8)

        def counts() -> tuple[int, int]:
            values = last_counters(diagnostics, "slip_detector")
            return int(values["trajectories"]), int(values["trajectories_ignored"])

        stop = threading.Event()

        def publish_states():  # 50 Hz: a trajectory after a stalled /joint_states would be ignored
            while not stop.wait(0.02):
                state = JointState(name=list(UR_JOINT_NAMES), position=list(PAPER_START_POSITIONS))
                state.header.stamp = ros_node.get_clock().now().to_msg()
                states.publish(state)

        threading.Thread(target=publish_states, daemon=True).start()
        diagnostics.wait_for(lambda: int(last_counters(diagnostics, "slip_detector")["joint_states"]) > 0, timeout=60)
        for topic in (announced, controller, announced):
            listened, ignored = counts()
            start = ros_node.get_clock().now().nanoseconds + 500_000_000
            topic.publish(trajectory_to_msg(move, nanoseconds_to_time(start)))
            diagnostics.wait_for(
                lambda listened=listened: counts()[0] == listened + 1,
                timeout=60,
                about=lambda topic=topic: f"{topic.topic_name}: not listened to ({counts()})",
            )
            assert counts()[1] == ignored

        listened, ignored = counts()
        announced.publish(JointTrajectory(joint_names=list(UR_JOINT_NAMES)))  # empty: ignored, with a warning
        diagnostics.wait_for(lambda: counts()[1] == ignored + 1, timeout=60, about=lambda: f"not ignored ({counts()})")
        assert counts()[0] == listened and detector.alive
        stop.set()
    finally:
        diagnostics.close()
