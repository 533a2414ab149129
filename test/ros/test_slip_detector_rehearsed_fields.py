"""slip_detector_node's rehearsed path fills the SlipEvent's new fields (alpha the configured object's demand
ratio, not |a| / (mu_s g)), and a calibration too small for the motion model still builds the references and
says so.

In this process, with the simulator's audio of one collection line (the helpers of
test_slip_detector_ordering): five object-free executions of one trajectory are a reference for
it, but one motion cannot make a motion calibration (4 executions of 2 or more motions).
"""

import math
import types

import pytest
import rclpy
from std_srvs.srv import SetBool

from hearing.test_motion_state import held_tilted
from ros.test_slip_detector_ordering import CUBE, LINE, Feed
from tray_transport.data.collection import line_joint_trajectory, straight_line_profile
from tray_transport.hearing.execution_listener import REHEARSED, HeardOnset
from tray_transport.hearing.motion_calibration import CALIBRATION_FILE
from tray_transport.model.robot import TrayRobot, level_tray_pose
from tray_transport.ros.conversions import trajectory_to_msg
from tray_transport.ros.slip_detector_node import key_of


@pytest.fixture(scope="module")
def detector(tmp_path_factory):
    from tray_transport.ros.slip_detector_node import SlipDetectorNode

    data_dir = tmp_path_factory.mktemp("noise")
    rclpy.init(args=["--ros-args", "-p", f"data_dir:={data_dir}", "-p", "mu_s:=0.21", "-p", "object_name:=cube"])
    node = SlipDetectorNode()
    events = []
    node._event_pub.publish = events.append
    yield node, events, data_dir
    node.destroy_node()
    rclpy.try_shutdown()


def test_a_rehearsed_event_names_its_background_object_ratio_and_confidence(detector):
    node, events, data_dir = detector
    robot = TrayRobot()
    q_start = robot.ik_tray_nearest(level_tray_pose(LINE[0]), seed=[1.46, -2.49, -1.75, -0.48, -1.57, -3.03])
    trajectory = line_joint_trajectory(robot, straight_line_profile(*LINE, 2.5, 10.0), q_start)
    feed = Feed(node, robot, q_start, trajectory)

    assert node._on_calibrate(SetBool.Request(data=True), SetBool.Response()).success
    for seed in range(5):
        feed.execution([], seed, audio_first=False)
    answer = node._on_calibrate(SetBool.Request(data=False), SetBool.Response())
    assert answer.success and "threshold" in answer.message  # the reference was built
    assert "motion calibration not built" in answer.message and "at least 4 executions of 2" in answer.message
    assert node.motion_executions.counts() == (5, 1) and not (data_dir / CALIBRATION_FILE).exists()

    onset = feed.execution([CUBE], 11, audio_first=False)
    assert onset is not None and len(events) == 1, "the slip was not heard"
    event = events[0]
    assert event.background == "rehearsed"
    assert list(event.object_names) == ["cube"] and list(event.demand_ratios) == [event.alpha]
    # A level line: the ratio is the horizontal acceleration over mu_s times the normal one (g + a_z).
    a = event.tray_linear_acceleration
    assert event.alpha == pytest.approx(math.hypot(a.x, a.y) / (0.21 * (9.81 + a.z)), rel=2e-3)
    threshold = node._detectors[key_of(trajectory_to_msg(trajectory))].detector.threshold
    assert event.confidence == pytest.approx(1.0 - math.exp(-event.score / threshold))
    assert 0.0 < event.confidence <= 1.0


def test_a_rehearsed_event_on_a_tilted_tray_carries_the_demand_ratio_not_the_acceleration(detector):
    """At rest with the tray tilted by theta, the cube's demand ratio is tan(theta) / mu_s, though |a| = 0."""
    node, events, _ = detector
    theta = 0.12
    held = held_tilted(TrayRobot(), theta)
    events.clear()
    run = types.SimpleNamespace(start_ns=10**9, trajectory=held)
    with node._lock:
        node._publish(run, HeardOnset(0.5, 4.0, 0.9, REHEARSED, CUBE))
    (event,) = events
    assert event.acceleration == pytest.approx(0.0, abs=1e-9)
    assert event.alpha == pytest.approx(math.tan(theta) / CUBE.mu_s, rel=1e-6)
    assert list(event.object_names) == ["cube"] and list(event.demand_ratios) == [event.alpha]
