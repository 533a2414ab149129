"""tray_transport_interfaces round-trip through real DDS between two processes."""

import time

import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from tray_transport_interfaces.msg import SlipEvent, TransportObject
from tray_transport_interfaces.srv import PlanTransport

from helpers.ros import NodeProcess


@pytest.fixture(scope="module")
def node(ros_node):
    return ros_node


def test_slip_event_published_in_one_process_arrives_in_another(node):
    peer = NodeProcess.module("helpers.interface_peer", "slip-publisher")
    received = []
    node.create_subscription(
        SlipEvent, "/slip_events", received.append, QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    )
    try:
        deadline = time.monotonic() + 30
        while not received and time.monotonic() < deadline:
            time.sleep(0.05)
        assert received, "no SlipEvent received over DDS"
        event = received[0]
        assert (event.header.stamp.sec, event.header.stamp.nanosec) == (12, 500_000_000)
        assert (event.onset_time.sec, event.onset_time.nanosec) == (12, 499_000_000)
        assert list(event.joint_state.name)[0] == "shoulder_pan_joint"
        assert list(event.joint_state.position) == pytest.approx([0.1, -1.0, 1.2, -0.5, -1.57, 0.3])
        assert (event.tray_linear_velocity.x, event.tray_linear_acceleration.x) == (0.3, 2.5)
        assert (event.object_name, event.material, event.mu_s) == ("cube", "PLA", 0.21)
        assert event.alpha == pytest.approx(2.5 / (0.21 * 9.81))
    finally:
        peer.stop()


def test_plan_transport_call_is_served_by_another_process(node):
    peer = NodeProcess.module("helpers.interface_peer", "plan-server")
    client = node.create_client(PlanTransport, "/plan_transport")
    try:
        assert client.wait_for_service(timeout_sec=30), "no /plan_transport server discovered"
        request = PlanTransport.Request()
        request.goal.header.frame_id = "base"
        request.goal.pose.position.x, request.goal.pose.position.y, request.goal.pose.position.z = 0.15, 0.8, 0.2
        request.goal.pose.orientation.w = 1.0
        request.objects = [
            TransportObject(name="cube", material="PLA", mass=0.05, mu_s=0.21),
            TransportObject(name="coin", material="cupronickel", mass=0.007, mu_s=0.21),
        ]
        request.friction_model = "coulomb"
        request.duration = 1.25
        future = client.call_async(request)
        deadline = time.monotonic() + 20
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.02)
        response = future.result()
        assert response.success
        assert response.message == "cube:0.21,coin:0.21|coulomb"
        assert response.duration == pytest.approx(2.25)
        assert list(response.trajectory.points[0].positions)[:3] == pytest.approx([0.15, 0.8, 0.2])
        assert response.min_friction_margin == 1.0
    finally:
        node.destroy_client(client)
        peer.stop()
