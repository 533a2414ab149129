"""The simulated workcell behind mock_ur5e_driver_node, through ROS."""

import time

import numpy as np
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from std_srvs.srv import Trigger
from tray_transport_interfaces.msg import AudioChunk, ObjectTruth, SlipEvent, TransportObject
from tray_transport_interfaces.srv import SetObjects
from visualization_msgs.msg import Marker, MarkerArray

from helpers.ros import NodeProcess
from tray_transport.model.description import PAPER_START_POSITIONS
from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import TrayRobot, level_tray_pose
from tray_transport.planning import TransportPlanner, TransportProblem
from tray_transport.ros.driver_client import DriverClient, wait_until

FS = 44100


@pytest.fixture(scope="module")
def driver():
    # These motions slide the cube on purpose: the driver's friction check is off.
    process = NodeProcess.module(
        "tray_transport.ros.mock_ur5e_driver_node", "--ros-args", "-p", "reject_friction_violations:=false"
    )
    process.wait_for_line("simulated workcell on", timeout=30)
    yield process
    assert process.stop() == 0


@pytest.fixture(scope="module")
def streams(driver, ros_node):
    record = {"audio": [], "onsets": [], "truth": [], "markers": []}
    reliable = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
    ros_node.create_subscription(AudioChunk, "/mock/contact_mic", record["audio"].append, qos_profile_sensor_data)
    ros_node.create_subscription(SlipEvent, "/mock/slip_onsets", record["onsets"].append, reliable)
    ros_node.create_subscription(ObjectTruth, "/mock/object_truth", record["truth"].append, reliable)
    ros_node.create_subscription(MarkerArray, "/markers", record["markers"].append, reliable)
    client = DriverClient(ros_node)
    client.wait_for_joint_state(timeout=30)
    return client, record


def call(node, service_type, name, request, timeout=10.0):
    client = node.create_client(service_type, name)
    assert client.wait_for_service(timeout_sec=timeout)
    future = client.call_async(request)
    deadline = time.monotonic() + timeout
    while not future.done():
        assert time.monotonic() < deadline
        time.sleep(0.01)
    node.destroy_client(client)
    return future.result()


def cube_msg(**changes):
    cube = TransportObject(name="cube", material="PLA", mass=0.1, mu_s=0.21)
    cube.centroid.z = 0.025
    for key, value in changes.items():
        setattr(cube, key, value)
    return cube


def test_bad_objects_are_refused(ros_node, streams):
    response = call(ros_node, SetObjects, "/mock/set_objects", SetObjects.Request(objects=[cube_msg(mu_s=-1.0)]))
    assert not response.success and "mu_s" in response.message


def test_fast_motion_slides_the_cube_with_ground_truth_and_gapless_audio(ros_node, streams):
    client, record = streams
    assert call(ros_node, SetObjects, "/mock/set_objects", SetObjects.Request(objects=[cube_msg()])).success
    robot = TrayRobot()
    q_start = client.wait_for_joint_state()
    np.testing.assert_allclose(q_start, PAPER_START_POSITIONS, atol=1e-9)
    q_goal = robot.ik_tray_nearest(level_tray_pose((0.15, 0.80, 0.20)), seed=q_start)
    plan = TransportPlanner(robot).plan(
        TransportProblem(q_start, q_goal, [TransportedObject("cube", (0, 0, 0.025), 0.21)], None)
    )
    record["audio"].clear()
    start_ns = client.send(plan.trajectory(robot.joint_names), start_in=0.3)
    wait_until(ros_node, start_ns + int((plan.duration + 0.5) * 1e9))
    time.sleep(0.2)

    assert record["onsets"], "no ground-truth slip onset"
    onset = record["onsets"][0]
    onset_ns = onset.onset_time.sec * 1_000_000_000 + onset.onset_time.nanosec
    assert start_ns < onset_ns < start_ns + int(plan.duration * 1e9)
    assert onset.object_name == "cube" and onset.speed > 0.0 and np.isinf(onset.score)
    # The truth carries the cube's demand ratio there: the friction scale at which it broke away, at most 1
    # but for the demand's rise within the 2 ms step that crossed it.
    assert list(onset.object_names) == ["cube"] and list(onset.demand_ratios) == [onset.alpha]
    assert 0.3 < onset.alpha <= 1.05
    assert record["truth"][-1].displacement_mm[0] > 5.0

    chunks = sorted(record["audio"], key=lambda c: c.first_sample_index)
    indices = np.array([c.first_sample_index for c in chunks])
    frames = np.array([len(c.data) for c in chunks])
    assert np.all(indices[1:] == indices[:-1] + frames[:-1]), "gaps in first_sample_index"
    assert all(c.sample_rate == FS and c.channels == 1 for c in chunks)
    # One clock: every chunk's stamp is the first chunk's plus its samples at 44.1 kHz...
    stamps = np.array([c.header.stamp.sec * 1_000_000_000 + c.header.stamp.nanosec for c in chunks], dtype=np.int64)
    expected = stamps[0] + np.round((indices - indices[0]) * 1e9 / FS).astype(np.int64)
    assert np.abs(stamps - expected).max() <= 1e9 / FS
    # ...and the joint states of the same moments carry the same clock.
    joint_stamps, _, _ = client.record.between(stamps[0], stamps[-1])
    assert len(joint_stamps) > 100
    assert abs((joint_stamps[-1] - stamps[-1]) * 1e-9) < 1024 / FS + 0.01
    # The slide is heard: the friction band is louder while the cube slides.
    audio = np.concatenate([np.asarray(c.data, dtype=float) for c in chunks])
    times = stamps[0] + np.arange(len(audio)) * 1e9 / FS
    near_onset = (times > onset_ns) & (times < onset_ns + 0.1e9)
    before = times < start_ns
    assert near_onset.any() and before.any()
    assert np.sqrt(np.mean(audio[near_onset] ** 2)) > 10 * np.sqrt(np.mean(audio[before] ** 2))


def test_the_object_markers_show_the_truth_and_turn_orange_while_the_cube_slides(streams):
    """After the slide above: each MarkerArray on /markers draws the objects where the truth of the same
    stamp has them (tray frame, standing on the tray), green at rest and orange while sliding."""
    _, record = streams
    truth_at = {(t.header.stamp.sec, t.header.stamp.nanosec): t for t in record["truth"]}
    colours, paired = set(), 0
    for array in record["markers"]:
        cylinders = [m for m in array.markers if m.ns == "objects" and m.action == Marker.ADD]
        if not cylinders:  # before the cube was set
            continue
        truth = truth_at.get((cylinders[0].header.stamp.sec, cylinders[0].header.stamp.nanosec))
        if truth is None:
            continue
        paired += 1
        (cube,) = cylinders
        assert array.markers[0].action == Marker.DELETEALL and cube.header.frame_id == "tray" and cube.text == "cube"
        assert (cube.pose.position.x, cube.pose.position.y) == (truth.positions[0].x, truth.positions[0].y)
        assert cube.pose.position.z == pytest.approx(truth.positions[0].z) and cube.scale.z == pytest.approx(0.05)
        rgb = tuple(round(c, 3) for c in (cube.color.r, cube.color.g, cube.color.b))  # float32 fields
        assert rgb == ((1.0, 0.6, 0.0) if truth.sliding[0] else (0.2, 0.75, 0.3)) or truth.fell_off[0]
        colours.add(rgb)
    assert paired > 20, f"{paired} marker arrays paired with a truth message"
    assert len(colours) >= 2, "the cube was never drawn both at rest and sliding"


def test_reset_puts_the_objects_back(ros_node, streams):
    _, record = streams
    assert call(ros_node, Trigger, "/mock/reset_objects", Trigger.Request()).success
    time.sleep(0.2)
    assert record["truth"][-1].displacement_mm[0] == 0.0
