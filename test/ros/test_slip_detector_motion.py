"""slip_detector_node hears a slide on a motion it never rehearsed, against the motion calibration.

On the simulated workcell (the mock driver's microphone on /mock/contact_mic): calibrated on
object-free executions of three out-and-back pairs of straight lines, the node builds the motion
calibration off its executor and writes it to <data_dir>/slip_calibration.npz. A new line, never
rehearsed, is then heard object-free (no event) and with a cube and a mug on the tray (announced
on the latched tray_objects topic, and set on the mock): the event is the cube's, at the mock's
ground-truth onset, its alpha and demand ratios those the executed motion's physics gives there.
Restarted on the same data_dir, the node loads the calibration and hears the slide again.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import SetBool
from tray_transport_interfaces.msg import SlipEvent, TrayObjects
from tray_transport_interfaces.srv import SetObjects
from visualization_msgs.msg import MarkerArray

from helpers.polling import eventually
from helpers.ros import NodeProcess, Topic, last_counters
from ros.test_mock_workcell_node import call, cube_msg
from tray_transport.data.collection import line_joint_trajectory, straight_line_profile
from tray_transport.hearing.execution_store import MotionExecutionStore
from tray_transport.hearing.motion_calibration import CALIBRATION_FILE
from tray_transport.hearing.motion_state import object_demand
from tray_transport.model.robot import TrayRobot, level_tray_pose
from tray_transport.model.trajectory import minimum_jerk, sample
from tray_transport.ros.conversions import time_to_nanoseconds, transport_object_from_msg
from tray_transport.ros.driver_client import DriverClient, wait_until
from tray_transport.ros.qos import LATCHED_MANY_PUBLISHERS

A, B, C, D = (0.20, 0.60, 0.20), (-0.30, 0.60, 0.20), (0.10, 0.45, 0.20), (-0.20, 0.70, 0.25)
NEW = (0.0, 0.50, 0.22)  # the line A -> NEW is never rehearsed
SEED = [1.46, -2.49, -1.75, -0.48, -1.57, -3.03]
DETECTOR = "tray_transport.ros.slip_detector_node"
ONSET_TOLERANCE = 0.1  # s: the motion model's onset (12 calibration executions) against the simulator's
# s: the same after a restart, whose gain estimate starts afresh (it is not saved): 79-105 ms late when measured
RESTARTED_ONSET_TOLERANCE = 0.15


def mug_msg():
    mug = cube_msg(name="mug", material="ceramic", mass=0.3, mu_s=0.9)  # holds where the cube slides
    mug.centroid.x, mug.centroid.z = 0.06, 0.04
    return mug


def start_detector(data_dir) -> NodeProcess:
    process = NodeProcess.module(
        DETECTOR,
        "--ros-args",
        "-p",
        "audio_topic:=/mock/contact_mic",
        "-p",
        "object_name:=configured",
        "-p",
        "mu_s:=0.5",
        "-p",
        "report_period:=0.3",
        "-p",
        f"data_dir:={data_dir}",
    )
    process.wait_for_line("slip detector up", timeout=60)
    return process


@pytest.fixture(scope="module")
def cell(ros_node, tmp_path_factory):
    robot = TrayRobot()
    start = robot.ik_tray_nearest(level_tray_pose(A), seed=SEED)
    driver = NodeProcess.module(
        "tray_transport.ros.mock_ur5e_driver_node",
        "--ros-args",
        "-p",
        f"initial_positions:={[float(x) for x in start]}",
        "-p",
        "reject_friction_violations:=false",  # the cube is made to slide
    )
    driver.wait_for_line("simulated workcell on", timeout=60)
    data_dir = tmp_path_factory.mktemp("detector")
    state = {"detector": start_detector(data_dir), "driver": driver}
    reliable = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    cell = Cell(
        ros_node,
        robot,
        start,
        data_dir,
        state,
        Topic(ros_node, SlipEvent, "/slip_events", reliable),
        Topic(ros_node, SlipEvent, "/mock/slip_onsets", reliable),
        Topic(ros_node, DiagnosticArray, "/diagnostics", 50),
        ros_node.create_publisher(TrayObjects, "/tray_objects", latched),
    )
    cell.client.wait_for_joint_state(timeout=60)
    yield cell
    state["detector"].stop()
    driver.stop()


class Cell:
    """The mock workcell, the detector and the topics the test reads."""

    def __init__(self, node, robot, start, data_dir, state, heard, truth, diagnostics, objects_pub):
        self.node, self.robot, self.start, self.data_dir, self.state = node, robot, start, data_dir, state
        self.heard, self.truth, self.diagnostics, self.objects_pub = heard, truth, diagnostics, objects_pub
        self.client = DriverClient(node)

    @property
    def detector(self) -> NodeProcess:
        return self.state["detector"]

    def line(self, p, q, a_lim, j_lim, q_start):
        return line_joint_trajectory(self.robot, straight_line_profile(p, q, a_lim, j_lim), q_start)

    def at_start(self) -> bool:
        return float(np.max(np.abs(self.client.wait_for_joint_state() - self.start))) < 2e-3

    def home(self, attempts=3) -> None:
        """Back to the start, slowly in joint space, from wherever a dropped trajectory left the arm."""
        for _ in range(attempts):
            if self.at_start():
                return
            here = self.client.wait_for_joint_state()
            self.execute(minimum_jerk(self.robot.joint_names, here, self.start, 3.0, 30))
        assert self.at_start(), "the arm did not get back to the start"

    def execute(self, trajectory) -> int:
        """Sends it to start 2 s from now (a loaded machine delays a long message) and waits for its end."""
        start_ns = self.client.send(trajectory, start_in=2.0)
        wait_until(self.node, start_ns + int((trajectory.duration + 0.5) * 1e9))
        return start_ns

    def motion_heard(self) -> int:
        values = last_counters(self.diagnostics, "slip_detector")
        return int(values["motion_executions_heard"]) if values else -1

    def out_and_back(self, out, back, attempts=3):
        """Runs `out` from the start, heard by the motion model (retried where the driver or the detector
        dropped it on a loaded machine), then `back`; (start ns of `out`, the start's joint positions)."""
        for _ in range(attempts):
            self.home()
            q_start = self.client.wait_for_joint_state()
            before = self.motion_heard()
            start_ns = self.execute(out)
            if self.at_start():
                continue  # the driver refused it (late): nothing moved
            listened = eventually(lambda before=before: self.motion_heard() > before, 20.0)
            self.execute(back)
            if listened:
                return start_ns, q_start
        pytest.fail(f"the new motion was not listened to in {attempts} attempts:\n{self.logs()}")

    def logs(self) -> str:
        return "\n".join(self.detector.lines[-30:] + self.state["driver"].lines[-30:])

    def events_within(self, topic: Topic, start_ns: int, duration: float) -> list:
        end_ns = start_ns + int((duration + 0.2) * 1e9)
        return [m for m in topic.messages if start_ns <= time_to_nanoseconds(m.onset_time) <= end_ns]


@pytest.fixture(scope="module")
def calibrated(cell):
    pairs = []
    q = cell.start
    for p, r, a_lim, j_lim in [(A, B, 1.5, 5.0), (A, C, 2.0, 8.0), (A, D, 1.8, 6.0)]:
        out = cell.line(p, r, a_lim, j_lim, q)
        pairs.append((out, cell.line(r, p, 1.0, 2.0, out.positions[-1])))
    assert call(cell.node, SetBool, "/slip_detector/calibrate", SetBool.Request(data=True)).success
    store = MotionExecutionStore(cell.data_dir)
    # Each motion twice (12 executions): with once each, object-free motions were heard in 1 of 5 runs.
    for _ in range(3):  # a loaded machine may drop an execution (stalled joint states, lost audio)
        for out, back in pairs:
            cell.home()
            cell.execute(out)
            if not cell.at_start():
                cell.execute(back)
        executions, motions = store.counts()
        if executions >= 12 and motions >= 4:
            break
    assert executions >= 12 and motions >= 4, f"{executions} executions of {motions} motions kept:\n" + "\n".join(
        cell.detector.lines
    )
    after = len(cell.detector.lines)
    answer = call(cell.node, SetBool, "/slip_detector/calibrate", SetBool.Request(data=False), timeout=30.0)
    # Each trajectory ran too few times for its own reference: what is built is the motion calibration.
    assert answer.success and "being built" in answer.message, answer.message
    built = cell.detector.wait_for_line(
        r"motion calibration of \d+ executions .* built in .*in use", timeout=400, after=after
    )
    assert (cell.data_dir / CALIBRATION_FILE).exists()
    return built


def publish_objects(cell, objects):
    assert call(cell.node, SetObjects, "/mock/set_objects", SetObjects.Request(objects=objects)).success
    cell.objects_pub.publish(TrayObjects(objects=objects))


def check_heard_slide(cell, start_ns, q_start, out, onset_tolerance=ONSET_TOLERANCE):
    """The event of `out`: the cube's, at the mock's onset, with the physics' demand ratios."""
    assert eventually(lambda: cell.events_within(cell.heard, start_ns, out.duration), 30.0), "the slide was not heard"
    truth = cell.events_within(cell.truth, start_ns, out.duration)
    assert truth, "the cube did not slide"
    event = cell.events_within(cell.heard, start_ns, out.duration)[0]
    assert event.background == "motion" and 0.0 < event.confidence <= 1.0
    assert list(event.object_names) == ["cube", "mug"] and len(event.demand_ratios) == 2
    assert (event.object_name, event.material, event.mu_s) == ("cube", "PLA", pytest.approx(0.21))
    onset_s = (time_to_nanoseconds(event.onset_time) - start_ns) * 1e-9
    truth_s = (min(time_to_nanoseconds(m.onset_time) for m in truth) - start_ns) * 1e-9
    assert onset_s == pytest.approx(truth_s, abs=onset_tolerance)
    # The demand ratios ||t|| / (mu_s s) the executed motion gives there (from the arm's state at the start).
    objects = [transport_object_from_msg(m) for m in (cube_msg(), mug_msg())]
    executed = out.with_start_state(q_start)
    demand = object_demand(cell.robot, executed, onset_s, objects)
    assert list(event.demand_ratios) == pytest.approx(list(demand.ratios), rel=1e-3)
    assert event.alpha == event.demand_ratios[0] and event.alpha > event.demand_ratios[1]
    assert len(event.joint_state.position) == 6
    assert abs(time_to_nanoseconds(event.header.stamp) - time_to_nanoseconds(event.onset_time)) <= 10_000_000
    check_onset_marker(cell, event, executed, onset_s, objects[0])


def check_onset_marker(cell, event, executed, onset_s, cube):
    """The onset is drawn on the latched /markers where the cube was then: its centroid carried by the
    executed motion's tray pose at the onset, in `base`."""
    arrays = []
    subscription = cell.node.create_subscription(MarkerArray, "/markers", arrays.append, LATCHED_MANY_PUBLISHERS)

    def onset_markers():
        return [m for a in arrays for m in a.markers if m.ns == "slip_onsets" and m.header.stamp == event.onset_time]

    assert eventually(onset_markers, 10.0), "no slip onset marker for the event"
    cell.node.destroy_subscription(subscription)
    marker = onset_markers()[-1]
    q, _, _ = sample(executed, [onset_s])
    expected = cell.robot.tray_pose(q[0]) @ np.append(cube.centroid, 1.0)
    assert marker.header.frame_id == "base" and marker.text == "cube"
    position = (marker.pose.position.x, marker.pose.position.y, marker.pose.position.z)
    np.testing.assert_allclose(position, expected[:3], atol=1e-6)


def test_a_new_object_free_motion_is_listened_to_and_not_heard(cell, calibrated):
    cell.diagnostics.wait_for(lambda: cell.motion_heard() >= 0, timeout=30)
    out = cell.line(A, NEW, 3.0, 10.0, cell.start)
    start_ns, _ = cell.out_and_back(out, cell.line(NEW, A, 1.0, 1.0, out.positions[-1]))
    time.sleep(1.0)
    assert not cell.events_within(cell.heard, start_ns, out.duration), "a slide was heard without an object"
    assert not cell.heard.messages, "a slide was heard without an object"


def test_a_slide_on_a_new_motion_is_heard_against_the_motion_model(cell, calibrated):
    publish_objects(cell, [cube_msg(), mug_msg()])
    out = cell.line(A, NEW, 3.0, 10.0, cell.start)
    start_ns, q_start = cell.out_and_back(out, cell.line(NEW, A, 1.0, 1.0, out.positions[-1]))
    check_heard_slide(cell, start_ns, q_start, out, RESTARTED_ONSET_TOLERANCE)


def test_a_restarted_detector_loads_the_calibration_and_hears_the_slide_again(cell, calibrated):
    assert cell.detector.stop() == 0
    cell.state["detector"] = start_detector(cell.data_dir)
    cell.detector.wait_for_line(r"slip detector up: .*motion calibration of \d+ executions", timeout=5)
    publish_objects(cell, [cube_msg(), mug_msg()])
    cell.diagnostics.wait_for(lambda: cell.motion_heard() == 0, timeout=30)  # the new process's reports
    out = cell.line(A, NEW, 3.0, 10.0, cell.start)
    start_ns, q_start = cell.out_and_back(out, cell.line(NEW, A, 1.0, 1.0, out.positions[-1]))
    check_heard_slide(cell, start_ns, q_start, out, RESTARTED_ONSET_TOLERANCE)
