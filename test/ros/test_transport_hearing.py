"""The demo's TransportHearing over DDS, against a stand-in for the slip detector and the mock driver.

The stand-in receives what the demo tells a detector (the latched tray objects, a late joiner
included; the announced trajectory with its stamp) and publishes slip events and true onsets
with known onset times, so which transport window each belongs to is known: an event counts
for a transport when its onset lies from the trajectory's start to 0.5 s after its end, the
first one is reported with its fields, one that arrives after its window closed (but before the
grace is over) still counts, and an event after the last window waits for the next.
"""

import time

import pytest
import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from trajectory_msgs.msg import JointTrajectory
from tray_transport_interfaces.msg import SlipEvent, TrayObjects

from helpers.ros import Topic
from tray_transport.apps.transport_hearing import TransportHearing
from tray_transport.model.description import PAPER_START_POSITIONS, UR_JOINT_NAMES
from tray_transport.model.objects import TransportedObject
from tray_transport.model.trajectory import minimum_jerk
from tray_transport.ros.conversions import nanoseconds_to_time, time_to_nanoseconds, trajectory_to_msg
from tray_transport.ros.driver_client import spin_in_background
from tray_transport.ros.qos import slip_events_publisher_qos

RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
S = 1_000_000_000  # ns


@pytest.fixture(scope="module")
def stand_in():
    """A node of its own, as the detector and the mock driver are."""
    node = rclpy.create_node("stand_in_detector")
    executor, _ = spin_in_background(node)
    yield node
    executor.shutdown()
    node.destroy_node()


def event(onset_ns: int, name: str = "", confidence: float = 0.0, background: str = "", alpha: float = 0.0):
    msg = SlipEvent(object_name=name, confidence=confidence, background=background, alpha=alpha)
    msg.onset_time = nanoseconds_to_time(onset_ns)
    return msg


def test_the_detector_is_told_the_objects_and_the_trajectory_and_heard_per_window(ros_node, stand_in):
    announced = Topic(stand_in, JointTrajectory, "/slip_detector/executions", RELIABLE)
    events = stand_in.create_publisher(SlipEvent, "/slip_events", slip_events_publisher_qos())
    onsets = stand_in.create_publisher(SlipEvent, "/mock/slip_onsets", RELIABLE)
    hearing = TransportHearing(ros_node, grace=0.5)
    hearing.wait_for_detector(timeout=60.0)

    objects = [
        TransportedObject("glass_0", (0.07, 0.0, 0.04), 0.17, 0.15, "glass"),
        TransportedObject("glass_1", (-0.07, 0.0, 0.04), 0.17, 0.15, "glass"),
    ]
    hearing.place(objects)
    late = Topic(stand_in, TrayObjects, "/tray_objects", LATCHED)  # joins after the objects were published
    late.wait_for(lambda: late.messages, timeout=60.0)
    tray = late.messages[-1]
    assert tray.header.frame_id == "tray"
    assert [(o.name, o.material, o.mu_s, o.mass) for o in tray.objects] == [
        (o.name, o.material, o.mu_s, o.mass) for o in objects
    ]
    assert [(o.centroid.x, o.centroid.y, o.centroid.z) for o in tray.objects] == [o.centroid for o in objects]

    t0 = ros_node.get_clock().now().nanoseconds
    move = minimum_jerk(UR_JOINT_NAMES, PAPER_START_POSITIONS, [p + 0.05 for p in PAPER_START_POSITIONS], 1.0, 8)
    hearing.announce(trajectory_to_msg(move, nanoseconds_to_time(t0)))
    announced.wait_for(lambda: announced.messages, timeout=60.0)
    assert time_to_nanoseconds(announced.messages[0].header.stamp) == t0
    assert len(announced.messages[0].points) == len(move.times)

    first, second = {"transport": "first"}, {"transport": "second"}
    hearing.record(first, t0, t0 + 1 * S)  # heard from t0 to t0 + 1.5 s
    hearing.record(second, t0 + 3 * S, t0 + 4 * S)  # to t0 + 4.5 s
    for msg in (
        event(t0 + int(1.4 * S), "glass_1", 0.4, "motion", 0.9),  # in the first window, after the trajectory's end
        event(t0 + int(0.3 * S), "glass_0", 0.7, "motion", 1.1),  # the first onset of the first window
        event(t0 + 2 * S, "glass_0"),  # between the windows
        event(t0 + int(4.6 * S), "glass_1", 0.5, "rehearsed"),  # after the last window
    ):
        events.publish(msg)
    for msg in (event(t0 + int(0.25 * S), "glass_0"), event(t0 + int(3.2 * S), "glass_1")):
        onsets.publish(msg)
    deadline = time.monotonic() + 60.0
    while hearing.received != (4, 2):
        assert time.monotonic() < deadline, hearing.received
        time.sleep(0.02)

    assert hearing.settle() == [first, second]
    assert first["hearing"] == {
        "heard": True,
        "events": 2,
        "onset_s": pytest.approx(0.3),
        "object_name": "glass_0",
        "alpha": 1.1,
        "confidence": 0.7,
        "background": "motion",
        "true_onset_s": pytest.approx(0.25),
        "true_object_name": "glass_0",
    }
    assert second["hearing"]["heard"] is False and second["hearing"]["events"] == 0
    assert second["hearing"]["onset_s"] is None and second["hearing"]["background"] is None
    assert second["hearing"]["true_onset_s"] == pytest.approx(0.2)  # slid, not heard
    assert second["hearing"]["true_object_name"] == "glass_1"

    # The event after the last window was kept for the next one, and what comes after a settle is heard too.
    third, fourth = {"transport": "third"}, {"transport": "fourth"}
    hearing.record(third, t0 + int(4.55 * S), t0 + 5 * S)
    events.publish(event(t0 + int(6.2 * S), "glass_0", 0.6, "motion"))
    onsets.publish(event(t0 + int(6.1 * S), "glass_0"))
    deadline = time.monotonic() + 60.0
    while hearing.received != (5, 3):
        assert time.monotonic() < deadline, hearing.received
        time.sleep(0.02)
    hearing.record(fourth, t0 + 6 * S, t0 + 7 * S)
    assert hearing.settle() == [third, fourth]
    assert third["hearing"]["heard"] is True
    assert third["hearing"]["onset_s"] == pytest.approx(0.05)
    assert third["hearing"]["background"] == "rehearsed"
    assert third["hearing"]["true_onset_s"] is None
    assert fourth["hearing"]["heard"] is True and fourth["hearing"]["events"] == 1
    assert fourth["hearing"]["onset_s"] == pytest.approx(0.2)
    assert fourth["hearing"]["true_onset_s"] == pytest.approx(0.1)
    assert hearing.settle() == []  # nothing left to settle
