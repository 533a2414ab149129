"""QoS of slip_events, in one place for the detector, the trainer and whoever stands in for them; and LATCHED,
the one profile of every topic whose latest message a late joiner must get (ROS 1's latched topics).

The slip detector publishes reliable + transient local with a bounded KEEP_LAST history, so a
trainer that was down (crashed, restarted) is sent the events it missed as soon as it matches
again; the trainer subscribes reliable + transient local (keep-all) and skips what its log
already holds (tray_transport.learning.event_log.slip_identity). DDS matching: a transient-local
publisher also serves volatile subscribers (the collector, the tests, the benchmarks: they get
only what is published after they match, as before), but a transient-local subscriber does not
match a volatile publisher, so anything that publishes slip events to the trainer must use
`slip_events_publisher_qos`.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

SLIP_EVENTS_TOPIC = "slip_events"  # relative: resolved in the node's namespace
# The slip detector's `~/executions`, where a trajectory sent through the controller's action is announced.
DETECTOR_EXECUTIONS_TOPIC = "slip_detector/executions"
DEFAULT_SLIP_EVENT_HISTORY = 1000  # events kept for late joiners: days of executions at one slip each
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
# A subscriber of a latched topic with several publishers (`markers`: the driver at 50 Hz, the planner and
# the detector now and then): each publisher's latest on matching, queued deep enough that the driver's
# stream does not overwrite the others' before the callback takes them (a depth of 1 lost them under load).
LATCHED_MANY_PUBLISHERS = QoSProfile(
    depth=50, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)


def slip_events_publisher_qos(history: int = DEFAULT_SLIP_EVENT_HISTORY) -> QoSProfile:
    """Reliable, transient local, the last `history` events kept for subscribers that join later."""
    if history < 1:
        raise ValueError(f"the slip event history must be >= 1, got {history}")
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=history,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )


def slip_events_subscriber_qos() -> QoSProfile:
    """The trainer's: reliable, transient local (the publisher's history on matching), keep-all
    (a burst waits in the queue instead of overwriting the oldest events not yet logged)."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
