"""planner_node against what any process can send it: friction models that would make it unsafe,
stuck or grow, durations below the joint-limit bound, and the new request and response fields."""

import math
import os
import re
import time

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from tray_transport_interfaces.msg import FrictionModel as FrictionModelMsg
from tray_transport_interfaces.msg import TransportObject
from tray_transport_interfaces.srv import PlanTransport

from helpers.ros import NodeProcess
from ros.test_planner_node import call, paper_request
from tray_transport.learning.alpha_model import train_alpha
from tray_transport.physics.friction import MAX_CURVE_POINTS
from tray_transport.planning import PlannerSettings
from tray_transport.resources import CONFIG_DIR

LATCHED = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
SEARCH_RESOLUTION = PlannerSettings().horizon * PlannerSettings().t_step_tolerance  # s of duration


@pytest.fixture(scope="module")
def models_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("models")


@pytest.fixture(scope="module")
def planner(models_dir):
    process = NodeProcess.module(
        "tray_transport.ros.planner_node",
        "--ros-args",
        "--params-file",
        str(CONFIG_DIR / "planner.yaml"),
        "-p",
        f"models_dir:={models_dir}",
    )
    process.wait_for_line("serving /plan_transport", timeout=60)
    yield process
    assert process.stop() == 0, "planner_node did not exit cleanly on SIGINT"


@pytest.fixture(scope="module")
def client(planner, ros_node):
    client = ros_node.create_client(PlanTransport, "/plan_transport")
    assert client.wait_for_service(timeout_sec=30)
    return client


@pytest.fixture(scope="module")
def models(planner, ros_node):
    publisher = ros_node.create_publisher(FrictionModelMsg, "/friction_model", LATCHED)
    deadline = time.monotonic() + 30
    while publisher.get_subscription_count() == 0:
        assert time.monotonic() < deadline, "the planner never subscribed to /friction_model"
        time.sleep(0.02)
    return publisher


def curve(name, version, alphas, speeds=None):
    speeds = np.linspace(0.0, 1.5, len(alphas)) if speeds is None else speeds
    return FrictionModelMsg(
        name=name,
        version=version,
        material="PLA",
        mu_s=0.21,
        speeds=list(map(float, speeds)),
        alphas=list(map(float, alphas)),
    )


def answer_line(planner, name, version, after, timeout=30.0) -> str:
    """The planner's log line that says what it did with model `name` v`version` (taken or refused)."""
    return planner.wait_for_line(rf"friction model '{re.escape(name)}' v{version} ", timeout=timeout, after=after)


def send(planner, models, message, timeout=30.0) -> str:
    seen = len(planner.lines)
    models.publish(message)
    return answer_line(planner, message.name, message.version, seen, timeout)


# alpha outside (0, 1]: never faster than Coulomb --------------------------------------------------------
def test_an_alpha_above_one_is_refused_and_the_previous_model_stays(planner, models, client):
    slower = 1.0 - 0.3 * np.linspace(0.0, 1.5, 16) ** 2
    assert "in force" in send(planner, models, curve("pla", 1, slower))
    coulomb = call(client, paper_request("coulomb"))
    before = call(client, paper_request("learned"))
    assert coulomb.success and before.success, (coulomb.message, before.message)
    for version, alpha in ((2, 5.0), (3, 1e300), (4, 1.0 + 1e-9)):
        line = send(planner, models, curve("pla", version, np.full(16, alpha)))
        assert "ignoring" in line and "the previous one stays" in line and "(0, 1]" in line, line
    after = call(client, paper_request("learned"))
    assert after.success and after.duration == pytest.approx(before.duration, abs=SEARCH_RESOLUTION)  # alpha 5: 0.743 s
    # No message may make the planner less safe than Coulomb: the learned plan is never faster.
    assert after.duration >= coulomb.duration - SEARCH_RESOLUTION
    assert planner.alive


# Weights: only regular files under models_dir, never blocking ------------------------------------------
def test_a_fifo_weights_path_neither_blocks_nor_is_read_and_the_next_model_is_taken(planner, models, models_dir):
    fifo = models_dir / "stuck.pt"
    os.mkfifo(fifo)
    try:
        seen = len(planner.lines)
        models.publish(FrictionModelMsg(name="stuck", version=1, weights_path=str(fifo)))
        # Published while the FIFO has no writer: the model after it must still be taken.
        assert "in force" in send(planner, models, curve("after_fifo", 1, np.full(8, 0.9)))
        line = answer_line(planner, "stuck", 1, seen)
        assert "ignoring" in line and "not a regular file" in line, line
    finally:
        try:  # frees a reader that did block (the old planner), so that the node can stop
            os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
        except OSError:  # ENXIO: nobody has it open for reading
            pass
        fifo.unlink()


def test_weights_outside_the_models_directory_are_refused_unread(planner, models, models_dir, tmp_path):
    outside = tmp_path / "model.pt"
    outside.write_bytes(b"not read")
    (models_dir / "escape.pt").symlink_to(outside)
    paths = [
        "/etc/passwd",
        "/dev/zero",
        "/dev/urandom",
        str(outside),
        str(models_dir / ".." / "model.pt"),
        str(models_dir / "escape.pt"),
        "relative/model.pt",
    ]
    for version, path in enumerate(paths, 1):
        line = send(planner, models, FrictionModelMsg(name="outside", version=version, weights_path=path))
        assert "ignoring" in line, line
        assert "not a file under the models directory" in line or "not absolute" in line, line
    assert planner.alive


def test_weights_under_the_models_directory_are_taken(planner, models, models_dir, client):
    speeds = np.linspace(0.1, 0.9, 12)
    path = train_alpha(speeds, 1.0 - 0.3 * speeds, name="net", material="PLA", mu_s=0.21, epochs=50).save(
        models_dir / "net_v1.pt"
    )
    line = send(planner, models, FrictionModelMsg(name="net", version=1, weights_path=str(path)), 60)
    assert "in force" in line, line
    plan = call(client, paper_request("net"))
    assert plan.success, plan.message


def test_a_curve_of_a_million_points_is_refused(planner, models):
    speeds = np.linspace(0.0, 2.0, 10**6)
    line = send(planner, models, curve("huge", 1, np.full(10**6, 0.9), speeds), timeout=60)
    assert "ignoring" in line and f"at most {MAX_CURVE_POINTS}" in line, line


def rss_kib(pid: int) -> int:
    with open(f"/proc/{pid}/status") as status:
        return int(next(line for line in status if line.startswith("VmRSS:")).split()[1])


def test_memory_stays_flat_over_100_model_messages(planner, models, models_dir):
    """Curves of the largest size under new names and weights files in turn: RSS after 110 messages
    stays within a few MiB of RSS after the first 10."""
    speeds = np.linspace(0.1, 0.9, 12)
    weights = [
        train_alpha(speeds, 1.0 - k * speeds, name=f"w{k}", material="PLA", mu_s=0.21, epochs=20).save(
            models_dir / f"w{k}_v1.pt"
        )
        for k in (0.1, 0.2, 0.3)
    ]
    grid = np.linspace(0.0, 2.0, MAX_CURVE_POINTS)

    def message(i):
        if i % 5 == 4:
            return FrictionModelMsg(name=f"weights{i}", version=i, weights_path=str(weights[i % 3]))
        return curve(f"curve{i}", i, 1.0 - 0.2 * grid / 2.0 - 0.01 * (i % 7), grid)

    for i in range(10):
        assert "in force" in send(planner, models, message(i), timeout=60)
    warm = rss_kib(planner.process.pid)
    for i in range(10, 110):
        assert "in force" in send(planner, models, message(i), timeout=60)
    grown = rss_kib(planner.process.pid) - warm
    print(f"\nplanner RSS {warm / 1024:.1f} MiB after 10 model messages, {grown / 1024:+.1f} MiB after 100 more")
    assert grown < 6 * 1024  # the old planner kept every curve: +23 MiB


# Durations below the joint-limit bound, and the new request and response fields -----------------------
def test_a_duration_of_a_nanosecond_is_refused_at_once_with_the_bound(client):
    response = call(client, paper_request(duration=1e-9))
    assert not response.success and "the joint limits need at least" in response.message, response.message
    assert response.search_steps == 0 and response.qp_solves == 0
    bound = float(re.search(r"at least ([0-9.]+) s", response.message)[1])
    assert response.duration_infeasible_below == pytest.approx(bound, abs=1e-4)
    fastest = call(client, paper_request("none"))
    assert fastest.success and fastest.duration >= bound - 1e-4  # a lower bound of any trajectory


def test_a_converged_plan_says_so_with_its_bracket(client):
    response = call(client, paper_request())
    assert response.success and response.time_optimal, response.message
    assert response.duration - SEARCH_RESOLUTION <= response.duration_infeasible_below < response.duration


def test_the_requested_max_planning_time_is_checked_and_capped(client):
    refused = call(client, paper_request(max_planning_time=-1.0))
    assert not refused.success and "max_planning_time must be >= 0" in refused.message
    refused = call(client, paper_request(max_planning_time=math.nan))
    assert not refused.success and "max_planning_time must be >= 0" in refused.message
    capped = call(client, paper_request(max_planning_time=1e6))
    assert capped.success and "clamped to this node's 10 s" in capped.message, capped.message


def test_a_short_requested_max_planning_time_returns_what_was_found_in_it(client):
    four = paper_request(max_planning_time=0.05)
    four.objects = [TransportObject(name=f"o{i}", mass=0.05, mu_s=0.17) for i in range(4)]
    for i, item in enumerate(four.objects):
        angle = i * math.pi / 2
        item.centroid.x, item.centroid.y, item.centroid.z = 0.08 * math.cos(angle), 0.08 * math.sin(angle), 0.025
    response = call(client, four)
    # 0.05 s is far too short for this task (about 0.24 s on an idle machine): either the fastest
    # trajectory found in it, flagged, or nothing feasible yet; never a plan that claims optimality.
    assert not response.time_optimal
    if response.success:
        assert "not proven time-optimal" in response.message
        assert response.duration_infeasible_below < response.duration
    else:
        assert "before any feasible trajectory was found" in response.message, response.message


def test_a_goal_quaternion_of_norm_1_001_is_refused(client, planner):
    request = paper_request()
    request.goal.pose.orientation.w = 1.001
    response = call(client, request)
    assert not response.success and "norm 1.001" in response.message and "<= 0.0001" in response.message
    request.goal.pose.orientation.w = 1.00005
    assert call(client, request).success
    assert planner.alive
