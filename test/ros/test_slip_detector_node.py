"""slip_detector_node on the simulated workcell: calibrate on object-free runs, then hear the slip."""

import time

import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_srvs.srv import SetBool
from tray_transport_interfaces.msg import SlipEvent
from tray_transport_interfaces.srv import SetObjects

from helpers.ros import NodeProcess
from ros.test_mock_workcell_node import call, cube_msg
from tray_transport.data.collection import line_joint_trajectory, straight_line_profile
from tray_transport.model.robot import TrayRobot, level_tray_pose
from tray_transport.ros.driver_client import DriverClient, wait_until

LINE = ((0.20, 0.60, 0.20), (-0.30, 0.60, 0.20))


@pytest.fixture(scope="module")
def nodes(tmp_path_factory):
    robot = TrayRobot()
    start = robot.ik_tray_nearest(level_tray_pose(LINE[0]), seed=[1.46, -2.49, -1.75, -0.48, -1.57, -3.03])
    driver = NodeProcess.module(
        "tray_transport.ros.mock_ur5e_driver_node",
        "--ros-args",
        "-p",
        f"initial_positions:={[float(x) for x in start]}",
        "-p",
        "reject_friction_violations:=false",  # the cube is made to slide
    )
    detector = NodeProcess.module(
        "tray_transport.ros.slip_detector_node",
        "--ros-args",
        "-p",
        "audio_topic:=/mock/contact_mic",
        "-p",
        "object_name:=cube",
        "-p",
        "material:=PLA",
        "-p",
        "mu_s:=0.21",
        "-p",
        f"data_dir:={tmp_path_factory.mktemp('noise')}",
    )
    driver.wait_for_line("simulated workcell on", timeout=30)
    detector.wait_for_line("slip detector up", timeout=30)
    yield robot, start, detector
    detector.stop()
    driver.stop()


def test_calibrated_detector_hears_the_slip_within_5_ms(ros_node, nodes):
    robot, start, detector = nodes
    client = DriverClient(ros_node)
    client.wait_for_joint_state(timeout=30)
    heard, truth = [], []
    reliable = QoSProfile(depth=20, reliability=ReliabilityPolicy.RELIABLE)
    ros_node.create_subscription(SlipEvent, "/slip_events", heard.append, reliable)
    ros_node.create_subscription(SlipEvent, "/mock/slip_onsets", truth.append, reliable)
    profile = straight_line_profile(*LINE, 2.5, 10.0)
    there = line_joint_trajectory(robot, profile, start)
    back = line_joint_trajectory(robot, straight_line_profile(LINE[1], LINE[0], 1.0, 1.0), there.positions[-1])

    def execute(trajectory):
        # The driver refuses a trajectory that arrives after its stamp (it would jump); on a loaded machine
        # a 600-point message has been seen to take over 1 s to arrive and be checked.
        start_ns = client.send(trajectory, start_in=2.0)
        wait_until(ros_node, start_ns + int((trajectory.duration + 0.3) * 1e9))
        return start_ns

    assert call(ros_node, SetBool, "/slip_detector/calibrate", SetBool.Request(data=True)).success
    for _ in range(3):
        execute(there)
        execute(back)  # slowly back, below any slip
    calibrated = call(ros_node, SetBool, "/slip_detector/calibrate", SetBool.Request(data=False))
    assert "threshold" in calibrated.message, calibrated.message
    assert not heard, "a slip was heard without an object"

    assert call(ros_node, SetObjects, "/mock/set_objects", SetObjects.Request(objects=[cube_msg()])).success
    execute(there)
    time.sleep(0.3)
    assert truth, "the cube did not slide"
    assert heard, "the slide was not heard"
    event, onset = heard[0], truth[0]
    error = abs(
        (event.onset_time.sec - onset.onset_time.sec) + (event.onset_time.nanosec - onset.onset_time.nanosec) * 1e-9
    )
    print(f"online onset error {error * 1e3:.2f} ms")
    assert error <= 0.005
    assert event.object_name == "cube" and event.mu_s == pytest.approx(0.21)
    assert event.alpha == pytest.approx(event.acceleration / (0.21 * 9.81))
    assert 0.1 < event.speed < 0.5 and len(event.joint_state.position) == 6
    joint_stamp = event.header.stamp.sec + event.header.stamp.nanosec * 1e-9
    onset_time = event.onset_time.sec + event.onset_time.nanosec * 1e-9
    # the nearest /joint_states stamp the detector received: within a few 2 ms periods (a loaded machine skips some)
    assert abs(joint_stamp - onset_time) <= 0.010
