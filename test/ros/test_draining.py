"""Draining subscriptions: a burst is taken in one executor wake-up, in order, nothing lost."""

import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Int32

from tray_transport.ros.draining import MAX_PER_WAKE_UP, create_draining_subscription

BURST = 3 * MAX_PER_WAKE_UP + 7


def test_a_burst_arrives_complete_and_in_order_in_few_wake_ups():
    rclpy.init()
    try:
        publisher_node, subscriber_node = rclpy.create_node("burst_publisher"), rclpy.create_node("burst_subscriber")
        qos = QoSProfile(depth=BURST, reliability=ReliabilityPolicy.RELIABLE)
        received, wake_ups = [], []
        subscription = create_draining_subscription(
            subscriber_node, Int32, "/draining_test", lambda msg: received.append(msg.data), qos
        )
        # Count the executor's wake-ups: every callback it starts (the first message of a burst).
        take_burst = subscription.callback
        subscription.callback = lambda msg: (wake_ups.append(msg.data), take_burst(msg))
        publisher = publisher_node.create_publisher(Int32, "/draining_test", qos)
        deadline = time.monotonic() + 20.0
        while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        for k in range(BURST):
            publisher.publish(Int32(data=k))
        time.sleep(1.0)  # all of it waits in the reader before the executor first looks

        executor = SingleThreadedExecutor()
        executor.add_node(subscriber_node)
        while len(received) < BURST and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        executor.shutdown()
        assert received == list(range(BURST))
        # At most MAX_PER_WAKE_UP a wake-up, so the executor looked 4 times, not BURST times.
        assert len(wake_ups) == -(-BURST // MAX_PER_WAKE_UP)
        assert wake_ups == list(range(0, BURST, MAX_PER_WAKE_UP))
    finally:
        rclpy.try_shutdown()
