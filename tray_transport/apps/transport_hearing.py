"""The demo's ear on its transports: what slip_detector_node heard of each, beside the mock's truth.

A transport goes to the controller through its FollowJointTrajectory action, which publishes
the trajectory nowhere, so the detector must be told, as the transport executor tells it:
before each execution `place` publishes the objects on the latched `tray_objects` (TrayObjects,
frame "tray"; reliable, transient local, depth 1), and once the controller has accepted the
goal `announce` publishes the stamped trajectory on `slip_detector/executions`. `record` keeps
the transport's window, from the trajectory's start to HEARD_AFTER_END_S s after its end (ROS
time), and `settle` fills in what was heard in each window kept: in fast mode the simulation runs
ahead of the detector, so it first gives the detector HEARING_GRACE s (wall clock) after the last
window closed. Then the events up to that window are dropped.
"""

from __future__ import annotations

import threading
import time

from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from trajectory_msgs.msg import JointTrajectory
from tray_transport_interfaces.msg import SlipEvent, TrayObjects

from tray_transport.apps.demo_protocol import HEARD_AFTER_END_S
from tray_transport.model.objects import TransportedObject
from tray_transport.ros.conversions import time_to_nanoseconds, transport_object_to_msg
from tray_transport.ros.qos import DETECTOR_EXECUTIONS_TOPIC, LATCHED, SLIP_EVENTS_TOPIC

HEARING_GRACE = 2.0  # s (wall) the detector may lag the simulation before a window's events are counted
TRAY_OBJECTS_TOPIC = "tray_objects"


class TransportHearing:
    """Tells the slip detector of the demo's transports and collects what it hears (see module doc).

    `node`: the demo's node (its clock is the driver's, the one every stamp here is in).
    `mock`: whether the mock driver's true onsets (mock/slip_onsets) are there to compare with.
    """

    def __init__(self, node: Node, mock: bool = True, grace: float = HEARING_GRACE):
        self.node, self.grace = node, grace
        self._lock = threading.Lock()
        self._heard: list[SlipEvent] = []
        self._truth_onsets: list[SlipEvent] = []
        self._received = [0, 0]  # slip events, true onsets, since start
        self._pending: list[tuple[dict, int, int]] = []  # (record, window start, window end), ns
        self._last_window_closed = 0.0  # time.monotonic() when the latest window was recorded
        self._objects_pub = node.create_publisher(TrayObjects, TRAY_OBJECTS_TOPIC, LATCHED)
        reliable = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
        self._announce = node.create_publisher(JointTrajectory, DETECTOR_EXECUTIONS_TOPIC, reliable)
        node.create_subscription(SlipEvent, SLIP_EVENTS_TOPIC, self._keep(self._heard, 0), reliable)
        if mock:
            node.create_subscription(SlipEvent, "mock/slip_onsets", self._keep(self._truth_onsets, 1), reliable)

    def _keep(self, sink: list, counter: int):
        def keep(msg: SlipEvent) -> None:
            with self._lock:
                sink.append(msg)
                self._received[counter] += 1

        return keep

    @property
    def received(self) -> tuple[int, int]:
        """(slip events, true onsets) received since start, in or out of any window."""
        with self._lock:
            return tuple(self._received)

    def wait_for_detector(self, timeout: float = 30.0) -> None:
        """Until the detector listens to the announcements and publishes slip_events here (discovery may lag)."""
        events = self.node.resolve_topic_name(SLIP_EVENTS_TOPIC)
        deadline = time.monotonic() + timeout
        while self._announce.get_subscription_count() == 0 or self.node.count_publishers(events) == 0:
            if time.monotonic() > deadline:
                raise TimeoutError(
                    f"no slip detector listens to {self._announce.topic_name} and publishes {events} within {timeout} s"
                )
            time.sleep(0.05)

    def place(self, objects: list[TransportedObject]) -> None:
        """The objects now on the tray (centroids in the tray frame, m), for the detector to attribute slips to."""
        tray = TrayObjects(objects=[transport_object_to_msg(o) for o in objects])
        tray.header.stamp, tray.header.frame_id = self.node.get_clock().now().to_msg(), "tray"
        self._objects_pub.publish(tray)

    def announce(self, trajectory: JointTrajectory) -> None:
        """An execution the controller accepted, stamped with its start: the detector listens to it."""
        self._announce.publish(trajectory)

    def record(self, record: dict, start_ns: int, end_ns: int) -> None:
        """Keep `record` (a transport's results) to be given its "hearing" by the next settle.

        start_ns, end_ns: the trajectory's start and end (ROS time, ns). Call it once the clock
        has passed end_ns + HEARD_AFTER_END_S, before the arm moves again.
        """
        with self._lock:
            self._pending.append((record, start_ns, end_ns + int(HEARD_AFTER_END_S * 1e9)))
            self._last_window_closed = time.monotonic()

    def settle(self) -> list[dict]:
        """Give every record kept its "hearing" (heard_in), HEARING_GRACE s after the last window closed; returns
        them."""
        with self._lock:
            wait = self._last_window_closed + self.grace - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        with self._lock:
            pending, self._pending = self._pending, []
            for record, start_ns, end_ns in pending:
                record["hearing"] = heard_in(self._heard, self._truth_onsets, start_ns, end_ns)
            if pending:
                last = max(end_ns for _, _, end_ns in pending)
                for events in (self._heard, self._truth_onsets):  # in place: the subscriptions append to these
                    events[:] = [e for e in events if time_to_nanoseconds(e.onset_time) > last]
        return [record for record, _, _ in pending]


def heard_in(heard: list[SlipEvent], truth_onsets: list[SlipEvent], start_ns: int, end_ns: int) -> dict:
    """What was heard in [start_ns, end_ns] (ROS time, ns), and the first true onset there.

    heard: whether the detector published an event with its onset in the window; events: how
    many; of the first (earliest onset): onset_s (s after start_ns), object_name, alpha,
    confidence, background (None where not heard); true_onset_s and true_object_name: the
    mock's first onset in the window (None where it reported none).
    """

    def in_window(events: list[SlipEvent]) -> list[SlipEvent]:
        inside = [e for e in events if start_ns <= time_to_nanoseconds(e.onset_time) <= end_ns]
        return sorted(inside, key=lambda e: time_to_nanoseconds(e.onset_time))

    def since_start(event: SlipEvent) -> float:
        return (time_to_nanoseconds(event.onset_time) - start_ns) * 1e-9

    events, truth = in_window(heard), in_window(truth_onsets)
    first = events[0] if events else None
    return {
        "heard": first is not None,
        "events": len(events),
        "onset_s": since_start(first) if first else None,
        "object_name": first.object_name if first else None,
        "alpha": first.alpha if first else None,
        "confidence": first.confidence if first else None,
        "background": first.background if first else None,
        "true_onset_s": since_start(truth[0]) if truth else None,
        "true_object_name": truth[0].object_name if truth else None,
    }
