"""view_node through its topics: bad messages are refused with a warning and the view keeps serving,
and the arm is drawn from the cell's /tf where the kinematics put it (not from a transform that is
no rotation, nor from some of the links); `tray-transport view BAG` replays a recorded bag to the
end and draws the arm where the bag's last joint state puts it (the page's status line against the
kinematics)."""

from __future__ import annotations

import copy
import math
import re
import time
import urllib.request

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from tf2_msgs.msg import TFMessage
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from tray_transport_interfaces.msg import FrictionModel, TrayObjects

from helpers.browser import page_text_with
from helpers.ros import NodeProcess
from ros.test_mock_workcell_node import cube_msg
from tray_transport.data.recording import BagRecorder
from tray_transport.model.description import PAPER_START_POSITIONS, UR_JOINT_NAMES
from tray_transport.model.link_transforms import LinkTransforms
from tray_transport.model.robot import TrayRobot
from tray_transport.ros.conversions import transform_msg
from tray_transport.ros.qos import LATCHED

PORT = 8794
FOLLOW_TOPIC = "/scaled_joint_trajectory_controller/joint_trajectory"


def page_is_served() -> bool:
    with urllib.request.urlopen(f"http://127.0.0.1:{PORT}", timeout=10) as answer:
        return answer.status == 200 and b"<html" in answer.read().lower()


@pytest.fixture
def view():
    process = NodeProcess.module("tray_transport.apps.cli", "view", "--port", str(PORT))
    process.wait_for_line("view up", timeout=60)
    yield process
    assert process.stop() == 0


def test_bad_messages_are_refused_and_the_view_keeps_serving(view, ros_node):
    models = ros_node.create_publisher(FrictionModel, "/friction_model", LATCHED)
    models.publish(FrictionModel(name="wild", version=3, speeds=[0.0, 1.0], alphas=[1.0, 2.0]))
    objects = ros_node.create_publisher(TrayObjects, "/tray_objects", LATCHED)
    objects.publish(TrayObjects(objects=[cube_msg(mu_s=-1.0)]))
    view.wait_for_line(r"friction model wild v3 not drawn: .*alpha", timeout=20)
    view.wait_for_line(r"tray_objects not drawn: .*mu_s", timeout=20)
    arm = ros_node.create_publisher(TFMessage, "/tf", 10)
    trajectories = ros_node.create_publisher(
        JointTrajectory, "/scaled_joint_trajectory_controller/joint_trajectory", 10
    )
    robot = TrayRobot()
    good = [transform_msg(link, Time()) for link in LinkTransforms(robot.model).moving(PAPER_START_POSITIONS)]
    not_a_rotation, zero = copy.deepcopy(good), copy.deepcopy(good)
    not_a_rotation[1].transform.rotation.x = math.nan
    zero[2].transform.rotation.w = zero[2].transform.rotation.x = 0.0
    zero[2].transform.rotation.y = zero[2].transform.rotation.z = 0.0
    for _ in range(20):
        for transforms in (not_a_rotation, zero, good[:3]):
            arm.publish(TFMessage(transforms=transforms))
        time.sleep(0.02)
    text = page_text_with(f"http://127.0.0.1:{PORT}", "waiting for the cell")  # no arm drawn from any of them
    assert "tray at [" not in text
    objects.publish(TrayObjects(objects=[cube_msg()]))
    arm.publish(TFMessage(transforms=good))
    text = page_text_with(f"http://127.0.0.1:{PORT}", "tray at [")
    shown = np.array([float(x) for x in re.search(r"tray at \[([^\]]+)\]", text).group(1).split(",")])
    np.testing.assert_allclose(shown, robot.tray_pose(PAPER_START_POSITIONS)[:3, 3], atol=2e-3)
    point = JointTrajectoryPoint(positions=[0.0] * 5)
    point.time_from_start.sec = 1
    trajectories.publish(JointTrajectory(joint_names=list(UR_JOINT_NAMES), points=[point]))
    view.wait_for_line(r"a trajectory not drawn", timeout=20)
    time.sleep(0.5)
    assert view.alive and page_is_served()


def test_a_bag_is_replayed_to_its_end_and_the_arm_drawn_where_it_ends(tmp_path):
    bag = tmp_path / "motion"
    q_end = np.array(PAPER_START_POSITIONS) + np.array([0.4, -0.2, 0.3, 0.0, 0.1, 0.0])
    with BagRecorder(bag) as recorder:
        recorder.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        for i in range(101):  # 1 s at 100 Hz, from the start to q_end
            q = np.array(PAPER_START_POSITIONS) + (q_end - PAPER_START_POSITIONS) * i / 100
            msg = JointState(name=list(UR_JOINT_NAMES), position=q.tolist())
            msg.header.stamp.sec, msg.header.stamp.nanosec = 100, i * 10_000_000
            recorder.write("/joint_states", 100_000_000_000 + i * 10_000_000, serialize_message(msg))
    process = NodeProcess.module("tray_transport.apps.cli", "view", "--port", str(PORT), str(bag))
    try:
        process.wait_for_line("view up", timeout=60)
        assert process.lines[0] == f"http://127.0.0.1:{PORT}"
        process.wait_for_line("replay of .* done", timeout=30)
        text = page_text_with(f"http://127.0.0.1:{PORT}", "tray at [")
    finally:
        assert process.stop() == 0
    expected = TrayRobot().tray_pose(q_end)[:3, 3]
    shown = np.array([float(x) for x in re.search(r"tray at \[([^\]]+)\]", text).group(1).split(",")])
    np.testing.assert_allclose(shown, expected, atol=2e-3)  # the status line rounds to 1 mm
