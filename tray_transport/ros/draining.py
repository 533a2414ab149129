"""Subscriptions that take a whole burst of messages per executor wake-up.

rclpy's executors rebuild their wait set for every message they take, which costs this
machine 100-200 us a message. The mock driver in fast mode publishes /joint_states in bursts
of up to 10 per 2 ms tick (~2,850 a second) and its audio at ~250 chunks a second, so every
subscriber spent most of a core on the executor alone. A draining subscription's callback,
once woken, also takes the messages already waiting in the reader, in order: measured with a
burst-publishing stand-in, 89 -> 36 us of subscriber CPU per joint state.
"""

from __future__ import annotations

from collections.abc import Callable

from rclpy.exceptions import InvalidHandle
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.subscription import Subscription

MAX_PER_WAKE_UP = 200  # then back to the executor, so other callbacks of the node get their turn


def create_draining_subscription(
    node: Node,
    msg_type,
    topic: str,
    callback: Callable,
    qos: QoSProfile,
    *,
    raw: bool = False,
    callback_group=None,
    event_callbacks=None,
) -> Subscription:
    """node.create_subscription(...) whose callback also receives the messages waiting behind the first.

    Only for a mutually exclusive callback group (a node's default): no other thread may take
    from the same subscription. `raw` hands the callback CDR bytes and `event_callbacks` sets the
    QoS event handlers, as create_subscription does.
    """
    subscription: Subscription | None = None

    def take_burst(first) -> None:
        callback(first)
        for _ in range(MAX_PER_WAKE_UP - 1):
            try:
                with subscription.handle:
                    taken = subscription.handle.take_message(subscription.msg_type, subscription.raw)
            except InvalidHandle:  # destroyed while we were taking
                return
            if taken is None:
                return
            callback(taken[0])

    subscription = node.create_subscription(
        msg_type, topic, take_burst, qos, raw=raw, callback_group=callback_group, event_callbacks=event_callbacks
    )
    return subscription
