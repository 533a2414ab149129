"""planner_node in its own process: /plan_transport over DDS, bad requests, live friction models."""

import math
import time

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from tray_transport_interfaces.msg import FrictionModel as FrictionModelMsg
from tray_transport_interfaces.msg import TransportObject
from tray_transport_interfaces.srv import PlanTransport
from visualization_msgs.msg import Marker, MarkerArray

from helpers.ros import NodeProcess
from tray_transport.model.description import UR_JOINT_NAMES
from tray_transport.resources import CONFIG_DIR
from tray_transport.ros.qos import LATCHED


@pytest.fixture(scope="module")
def planner_process():
    process = NodeProcess.module(
        "tray_transport.ros.planner_node", "--ros-args", "--params-file", str(CONFIG_DIR / "planner.yaml")
    )
    process.wait_for_line("serving /plan_transport", timeout=30)
    yield process
    assert process.stop() == 0, "planner_node did not exit cleanly on SIGINT"


@pytest.fixture(scope="module")
def node(planner_process, ros_node):
    return ros_node


@pytest.fixture(scope="module")
def client(node):
    client = node.create_client(PlanTransport, "/plan_transport")
    assert client.wait_for_service(timeout_sec=30)
    return client


def paper_request(friction_model="coulomb", **changes):
    request = PlanTransport.Request()
    for stamped, (x, y, z) in ((request.start, (0.75, 0.30, 0.20)), (request.goal, (0.15, 0.80, 0.20))):
        stamped.header.frame_id = "base"
        stamped.pose.position.x, stamped.pose.position.y, stamped.pose.position.z = x, y, z
        stamped.pose.orientation.w = 1.0
    cube = TransportObject(name="cube", material="PLA", mass=0.05, mu_s=0.21)
    cube.centroid.z = 0.025
    request.objects = [cube]
    request.friction_model = friction_model
    for key, value in changes.items():
        setattr(request, key, value)
    return request


def call(client, request, timeout=30.0):
    future = client.call_async(request)
    deadline = time.monotonic() + timeout
    while not future.done():
        assert time.monotonic() < deadline, "no answer from /plan_transport"
        time.sleep(0.01)
    return future.result()


def test_paper_task_is_planned_over_dds(client):
    response = call(client, paper_request())
    assert response.success, response.message
    trajectory = response.trajectory
    assert list(trajectory.joint_names) == list(UR_JOINT_NAMES)
    assert len(trajectory.points) == 32
    last = trajectory.points[-1]
    assert last.time_from_start.sec + last.time_from_start.nanosec * 1e-9 == pytest.approx(response.duration, abs=1e-8)
    assert all(len(p.accelerations) == 6 for p in trajectory.points)
    assert list(last.velocities) == [0.0] * 6
    assert 0.7 < response.duration < 1.3
    assert response.min_friction_margin >= 0.0
    assert response.sqp_iterations > 0 and response.search_steps > 0
    assert response.t_step == pytest.approx(response.duration / 32)


def test_the_planned_tray_path_is_latched_on_markers_from_start_to_goal(node, client):
    """A viewer that joins after the plan still gets its tray path, in `base`, from the requested start
    to the requested goal (the tray origin's positions at the plan's knots)."""
    response = call(client, paper_request())
    assert response.success, response.message
    arrays = []
    subscription = node.create_subscription(MarkerArray, "/markers", arrays.append, LATCHED)
    deadline = time.monotonic() + 10
    while not arrays and time.monotonic() < deadline:
        time.sleep(0.02)
    node.destroy_subscription(subscription)
    assert arrays, "no latched MarkerArray on /markers"
    (path,) = arrays[-1].markers
    assert path.ns == "planned_tray_path" and path.type == Marker.LINE_STRIP and path.header.frame_id == "base"
    points = np.array([[p.x, p.y, p.z] for p in path.points])
    assert len(points) == 33  # H = 32 steps
    np.testing.assert_allclose(points[0], (0.75, 0.30, 0.20), atol=1e-6)
    np.testing.assert_allclose(points[-1], (0.15, 0.80, 0.20), atol=1e-6)
    # The path is the tray's: its steps are no longer than the tray's peak speed allows in one t_step.
    assert np.linalg.norm(np.diff(points, axis=0), axis=1).max() < 3.0 * response.t_step


def bad(**changes):
    def edit(request):
        for path, value in changes.items():
            target = request
            *parents, leaf = path.split(".")
            for parent in parents:
                target = getattr(target, parent) if not parent.isdigit() else target[int(parent)]
            setattr(target, leaf, value)
        return request

    return edit


BAD_REQUESTS = {
    "position is not finite": bad(**{"goal.pose.position.x": math.nan}),
    "orientation is not finite": bad(**{"start.pose.orientation.z": math.inf}),
    "has norm 0": bad(**{"goal.pose.orientation.w": 0.0}),
    "unit quaternion": bad(**{"goal.pose.orientation.x": 0.5}),
    "unknown goal frame 'world'": bad(**{"goal.header.frame_id": "world"}),
    "out of reach": bad(**{"goal.pose.position.x": 1.5}),
    "mu_s must be in (0, 2]": bad(**{"objects.0.mu_s": 0.0}),
    "mass must be > 0": bad(**{"objects.0.mass": -1.0}),
    "off the tray": bad(**{"objects.0.centroid.x": 0.5}),
    "duration must be >= 0": bad(duration=-0.5),
    "exceeds the 60": bad(duration=1e9),
    "unknown friction_model 'velvet'": bad(friction_model="velvet"),
    "no /joint_states has arrived": bad(start_from_current_state=True),
    "no trajectory of 0.1000 s": bad(duration=0.1),
}


@pytest.mark.parametrize("reason", list(BAD_REQUESTS))
def test_bad_request_gets_a_clear_error_and_the_node_keeps_serving(client, planner_process, reason):
    response = call(client, BAD_REQUESTS[reason](paper_request()))
    assert not response.success
    assert reason in response.message
    assert planner_process.alive


def test_too_many_objects_are_refused(client):
    request = paper_request()
    request.objects = [TransportObject(name=f"o{i}", mass=0.01, mu_s=0.3) for i in range(1000)]
    response = call(client, request)
    assert not response.success and "at most" in response.message


def test_learned_model_takes_effect_without_restart_and_while_planning(node, client, planner_process):
    assert "no learned model" in call(client, paper_request("learned")).message
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    publisher = node.create_publisher(FrictionModelMsg, "/friction_model", latched)
    model = FrictionModelMsg(name="pla", version=1, material="PLA", mu_s=0.21)
    model.speeds = np.linspace(0.0, 1.5, 16).tolist()
    model.alphas = (1.0 - 0.3 * np.linspace(0.0, 1.5, 16) ** 2).tolist()
    # Publish while a plan is running (four objects, ~0.2 s): the subscription must not wait
    # for it. The publisher is matched first, so discovery cannot delay the model past the plan.
    deadline = time.monotonic() + 20.0
    while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.01)
    four = paper_request("coulomb")
    four.objects = [TransportObject(name=f"o{i}", mass=0.05, mu_s=0.17) for i in range(4)]
    for i, item in enumerate(four.objects):
        item.centroid.x, item.centroid.y, item.centroid.z = (
            0.08 * math.cos(i * math.pi / 2),
            0.08 * math.sin(i * math.pi / 2),
            0.025,
        )
    seen = len(planner_process.lines)
    future = client.call_async(four)
    time.sleep(0.05)
    publisher.publish(model)
    planner_process.wait_for_line("friction model 'pla' v1", timeout=20, after=seen)
    while not future.done():
        time.sleep(0.01)
    assert future.result().success
    lines = list(enumerate(planner_process.lines[seen:], seen))
    received = next(i for i, line in lines if "friction model 'pla' v1" in line)
    answered = next(i for i, line in lines if "planned 'coulomb'" in line)
    assert received < answered, "the model arrived only after the plan finished"
    coulomb = call(client, paper_request("coulomb"))
    learned = call(client, paper_request("learned"))
    by_name = call(client, paper_request("pla"))
    assert learned.success and by_name.success, learned.message
    assert learned.duration > coulomb.duration
    assert by_name.duration == pytest.approx(learned.duration)
    # The response names the model it planned with: 'learned' resolved, and its version.
    assert (coulomb.friction_model_name, coulomb.friction_model_version) == ("coulomb", 0)
    assert (learned.friction_model_name, learned.friction_model_version) == ("pla", 1)
    assert (by_name.friction_model_name, by_name.friction_model_version) == ("pla", 1)
    node.destroy_publisher(publisher)


def test_valid_request_still_succeeds_after_the_bad_ones(client):
    assert call(client, paper_request()).success
