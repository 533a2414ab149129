"""mock_ur5e_driver_node in its own process: execution to 1e-6 rad, rejections, survival.

What holds on a loaded machine is asserted: stamps on the 2 ms controller grid, the
interpolation at every stamp received. How many states arrive per second is the machine's
business (bench/bench_driver_rates.py measures it).
"""

import time

import numpy as np
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from helpers.ros import NodeProcess, Topic
from tray_transport.model.description import PAPER_START_POSITIONS, UR_JOINT_NAMES
from tray_transport.model.trajectory import JointTrajectoryData, minimum_jerk, sample
from tray_transport.ros.conversions import seconds_to_duration, trajectory_from_msg, trajectory_to_msg
from tray_transport.ros.driver_client import DriverClient, wait_until

REJECTED = r"trajectory rejected: "
PERIOD_NS = 2_000_000  # the controller's 500 Hz cycle


@pytest.fixture(scope="module")
def driver():
    process = NodeProcess.module("tray_transport.ros.mock_ur5e_driver_node")
    process.wait_for_line("mock ur5e driver up", timeout=30)
    yield process
    assert process.stop() == 0, "the driver did not exit cleanly on SIGINT"


@pytest.fixture(scope="module")
def client(driver, ros_node):
    client = DriverClient(ros_node)
    client.wait_for_joint_state(timeout=30)
    return client


def execute_and_compare(client, trajectory_msg, start_in=1.0):
    """Send a message, wait for the motion to end, return the max deviation from the JTC interpolation."""
    q_start = client.record.latest()[1]
    expected_plan = trajectory_from_msg(trajectory_msg).reordered(UR_JOINT_NAMES).with_start_state(q_start)
    start_ns = client.node.get_clock().now().nanoseconds + int(start_in * 1e9)
    trajectory_msg.header.stamp.sec, trajectory_msg.header.stamp.nanosec = divmod(start_ns, 1_000_000_000)
    client.publish(trajectory_msg)
    end_ns = start_ns + int((expected_plan.duration + 0.2) * 1e9)
    wait_until(client.node, end_ns + int(0.15e9))
    stamps, positions, velocities = client.record.between(start_ns - int(0.1e9), end_ns)
    assert_on_the_controller_grid(stamps)
    during = np.count_nonzero((stamps >= start_ns) & (stamps <= start_ns + int(expected_plan.duration * 1e9)))
    assert during >= 10, f"only {during} joint states during the {expected_plan.duration:.2f} s motion to compare with"
    q, qd, _ = sample(expected_plan, (stamps - start_ns) * 1e-9)
    before = stamps < start_ns
    q[before], qd[before] = q_start, 0.0
    return np.abs(positions - q).max(), np.abs(velocities - qd).max(), positions[-1]


def assert_on_the_controller_grid(stamps):
    """Stamps (ns) strictly increasing, whole controller cycles apart (a skipped cycle is allowed)."""
    steps = np.diff(stamps)
    assert np.all(steps > 0), "joint states out of order or repeated"
    off = sorted(set(steps % PERIOD_NS) - {0})
    assert not off, f"stamps off the 2 ms grid: steps {off[:5]} ns off"


def test_joint_states_are_stamped_on_the_controller_grid_with_ur_names(driver, client):
    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    states = Topic(client.node, JointState, "/joint_states", reliable)
    try:
        states.wait_for(lambda: len(states.messages) >= 3, timeout=30)
        assert all(list(msg.name) == list(UR_JOINT_NAMES) for msg in states.messages)
    finally:
        states.close()
    time.sleep(0.5)
    latest_ns, _ = client.record.latest()
    stamps, positions, velocities = client.record.between(latest_ns - int(0.4e9), latest_ns)
    assert len(stamps) >= 2
    assert_on_the_controller_grid(stamps)
    np.testing.assert_allclose(positions[-1], PAPER_START_POSITIONS, atol=1e-12)
    np.testing.assert_array_equal(velocities, 0.0)


def test_valid_trajectory_is_executed_as_the_controller_interpolates_it(client):
    q0 = client.record.latest()[1]
    goal = q0 + np.array([0.4, -0.2, 0.3, 0.1, -0.3, 0.5])
    # Quintic (positions, velocities, accelerations), in a shuffled joint order.
    plan = minimum_jerk(UR_JOINT_NAMES, q0, goal, 1.2, 12)
    order = [3, 0, 5, 1, 4, 2]
    msg = trajectory_to_msg(plan.reordered([UR_JOINT_NAMES[i] for i in order]))
    position_error, velocity_error, final = execute_and_compare(client, msg)
    assert position_error <= 1e-6
    assert velocity_error <= 1e-6
    np.testing.assert_allclose(final, goal, atol=1e-9)


def test_cubic_and_linear_trajectories_follow_their_interpolation(client):
    q0 = client.record.latest()[1]
    plan = minimum_jerk(UR_JOINT_NAMES, q0, q0 - 0.2, 0.8, 8)
    cubic = trajectory_to_msg(plan)
    for point in cubic.points:
        point.accelerations = []
    assert execute_and_compare(client, cubic)[0] <= 1e-6
    q0 = client.record.latest()[1]
    # Fine enough that the velocity steps at its points stay under the acceleration limit (40 rad/s^2 over 2 ms).
    linear = trajectory_to_msg(minimum_jerk(UR_JOINT_NAMES, q0, q0 + 0.1, 1.0, 25))
    for point in linear.points:
        point.velocities, point.accelerations = [], []
    assert execute_and_compare(client, linear)[0] <= 1e-6


def invalid_trajectories(q0):
    plan = minimum_jerk(UR_JOINT_NAMES, q0, q0 + 0.1, 1.0, 5)
    good = trajectory_to_msg(plan)

    def variant(edit):
        msg = trajectory_to_msg(trajectory_from_msg(good))
        edit(msg)
        return msg

    def unknown(m):
        m.joint_names[1] = "shoulder_lift"

    def stalled(m):
        m.points[2].time_from_start = m.points[1].time_from_start

    def still_moving(m):
        m.points[-1].velocities = [0.1] * 6

    def beyond_elbow_limit(m):
        for p in m.points:
            p.positions[2] = 3.5
            p.velocities, p.accelerations = [], []

    def ragged(m):
        m.points[1].velocities = [0.0] * 5

    return {
        "joint count mismatch": trajectory_to_msg(
            JointTrajectoryData(UR_JOINT_NAMES[:5], plan.times, plan.positions[:, :5])
        ),
        "unknown joints": variant(unknown),
        "empty trajectory": JointTrajectory(joint_names=list(UR_JOINT_NAMES)),
        "not strictly increasing": variant(stalled),
        "nonzero velocity at the last point": variant(still_moving),
        "position limit exceeded on elbow_joint": variant(beyond_elbow_limit),
        "5 velocities for 6 joints": variant(ragged),
        "non-finite": JointTrajectory(
            joint_names=list(UR_JOINT_NAMES),
            points=[JointTrajectoryPoint(positions=[float("nan")] * 6, time_from_start=seconds_to_duration(1.0))],
        ),
    }


@pytest.mark.parametrize("reason", list(invalid_trajectories(np.zeros(6))))
def test_invalid_trajectory_is_rejected_and_the_arm_stays_put(driver, client, reason):
    q_before = client.record.latest()[1]
    msg = invalid_trajectories(q_before)[reason]
    seen = len(driver.lines)
    client.publish(msg)
    line = driver.wait_for_line(REJECTED, timeout=10, after=seen)
    assert reason in line
    time.sleep(0.3)
    assert driver.alive
    np.testing.assert_allclose(client.record.latest()[1], q_before, atol=0)


def test_driver_still_executes_after_rejections(client):
    q0 = client.record.latest()[1]
    msg = trajectory_to_msg(minimum_jerk(UR_JOINT_NAMES, q0, q0 + 0.05, 0.5, 5))
    assert execute_and_compare(client, msg)[0] <= 1e-6
