"""The mock driver checks the motion as executed, from the arm's state when a trajectory takes over.

Each way past the old checks (issue #14) is sent over DDS as any node could send it: the
driver refuses it with the reason, and /joint_states never shows a jump or a velocity over
the limit. Late and replacing trajectories that are safe run as the JTC runs them: from the
arm's state at the takeover, then along their own points at their own times. Big messages
are parsed and checked off the 500 Hz publishing path: the stamps of /joint_states keep
coming without a gap while they are.
"""

import time

import numpy as np
import pytest
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from helpers.ros import NodeProcess
from tray_transport.model.description import UR_JOINT_NAMES
from tray_transport.model.trajectory import JointTrajectoryData, executed_motion, minimum_jerk, sample
from tray_transport.ros.conversions import nanoseconds_to_time, seconds_to_duration, trajectory_to_msg
from tray_transport.ros.driver_client import DriverClient, wait_until

VELOCITY_LIMIT = np.pi  # rad/s, every joint of config/ur5e.yaml
PAN = np.eye(6)[0]  # a move of shoulder_pan_joint alone
MAX_STAMP_GAP = 0.25  # s between consecutive /joint_states stamps while a big message is handled


@pytest.fixture(scope="module")
def driver():
    process = NodeProcess.module(
        "tray_transport.ros.mock_ur5e_driver_node", "--ros-args", "-p", "simulate_workcell:=false"
    )
    process.wait_for_line("mock ur5e driver up", timeout=60)
    yield process
    assert process.stop() == 0, "the driver did not exit cleanly on SIGINT"


@pytest.fixture(scope="module")
def client(driver, ros_node):
    client = DriverClient(ros_node)
    client.wait_for_joint_state(timeout=30)
    client.wait_for_trajectory_subscriber(timeout=30)
    return client


def now_ns(client) -> int:
    return client.node.get_clock().now().nanoseconds


def points(q0, *moves, velocities=None) -> JointTrajectory:
    """An unstamped trajectory through q0 + delta at each (time_from_start s, delta rad) of `moves`."""
    msg = JointTrajectory(joint_names=list(UR_JOINT_NAMES))
    for t, delta in moves:
        point = JointTrajectoryPoint(positions=(q0 + delta).tolist(), time_from_start=seconds_to_duration(t))
        if velocities is not None:
            point.velocities = list(velocities)
        msg.points.append(point)
    return msg


def states_since(client, since_ns: int):
    return client.record.between(since_ns, 2**62)


def assert_no_jump_and_no_overspeed(stamps, positions, velocities):
    """Reported velocities within the limit, and no two consecutive positions farther apart than
    the limit allows in the time between their stamps (a jump shows there, whatever velocity is reported)."""
    assert len(stamps) >= 2
    assert np.abs(velocities).max() <= VELOCITY_LIMIT + 1e-9, f"reported {np.abs(velocities).max():.3f} rad/s"
    speed = np.abs(np.diff(positions, axis=0)) / (np.diff(stamps) * 1e-9)[:, None]
    assert speed.max() <= VELOCITY_LIMIT + 1e-6, f"positions moved at {speed.max():.3f} rad/s between two states"


def bypasses(q0, now):
    """The messages of issue #14 that the old checks let through (and two more of the same kind)."""
    past = minimum_jerk(UR_JOINT_NAMES, q0, q0 + 0.3 * PAN, 1.0, 20)
    spike = points(q0, (0.5011, 0 * PAN), (0.5014, 0.01 * PAN), (0.5017, 0 * PAN))  # between two 500 Hz samples
    return {
        "6 rad in 1 s, the segment from the current state": (
            points(q0, (1.0, -6.0 * PAN)),
            r"velocity limit exceeded on shoulder_pan_joint: 6\.0",
        ),
        "6 rad at time_from_start 0": (
            points(q0, (0.0, -6.0 * PAN)),
            r"position jump of 6 rad on shoulder_pan_joint .* time_from_start 0",
        ),
        "1 rad in 0.01 s": (points(q0, (0.01, PAN)), r"velocity limit exceeded on shoulder_pan_joint: 100\.0"),
        "1 rad at time_from_start 0": (
            points(q0, (0.0, PAN)),
            r"position jump of 1 rad on shoulder_pan_joint .* time_from_start 0",
        ),
        "stamped 0.5 s in the past": (
            trajectory_to_msg(past, nanoseconds_to_time(now - int(0.5e9))),
            r"position jump of 0\.\d+ rad on shoulder_pan_joint .* takes over 0\.\d+ s after its start",
        ),
        "a velocity step of 0.5 rad/s from rest": (
            points(q0, (1.0, 0.5 * PAN)),
            r"acceleration limit exceeded on shoulder_pan_joint: a velocity step of 0\.5 ",
        ),
        "a 33 rad/s spike between two samples": (spike, r"velocity limit exceeded on shoulder_pan_joint: 33\.3"),
    }


@pytest.mark.parametrize("bypass", list(bypasses(np.zeros(6), 0)))
def test_a_way_past_the_old_checks_is_refused_and_never_executed(driver, client, bypass):
    q0 = client.record.latest()[1]
    sent_ns = now_ns(client)
    msg, reason = bypasses(q0, sent_ns)[bypass]
    seen = len(driver.lines)
    client.publish(msg)
    wait_until(client.node, sent_ns + int(1.5e9))  # past the end of the motion it would have been
    stamps, positions, velocities = states_since(client, sent_ns)
    assert_no_jump_and_no_overspeed(stamps, positions, velocities)
    np.testing.assert_array_equal(positions, np.broadcast_to(q0, positions.shape))
    assert driver.wait_for_line(reason, timeout=30, after=seen)
    assert driver.alive


def test_a_late_trajectory_runs_from_the_arms_state_then_at_its_own_times(driver, client):
    q0 = client.record.latest()[1]
    # Cubic, first point 2 s after the stamp: arriving ~0.3 s late, the controller still has time to get there.
    late = JointTrajectoryData(
        UR_JOINT_NAMES, np.array([2.0, 3.0]), q0 + np.outer([0.1, 0.2], PAN), np.outer([0.1, 0.0], PAN)
    )
    sent_ns = now_ns(client)
    stamp_ns = sent_ns - int(0.3e9)
    seen = len(driver.lines)
    client.publish(trajectory_to_msg(late, nanoseconds_to_time(stamp_ns)))
    line = driver.wait_for_line("executing a trajectory", timeout=30, after=seen)
    assert "taking over 0." in line
    wait_until(client.node, stamp_ns + int(3.3e9))
    stamps, positions, velocities = states_since(client, sent_ns)
    assert_no_jump_and_no_overspeed(stamps, positions, velocities)
    own = stamps >= stamp_ns + int(2e9)  # past the first point: the trajectory's own interpolation, from its stamp
    q, qd, _ = sample(late, (stamps[own] - stamp_ns) * 1e-9)
    np.testing.assert_allclose(positions[own], q, atol=1e-6)
    np.testing.assert_allclose(velocities[own], qd, atol=1e-6)
    np.testing.assert_allclose(positions[-1], q0 + 0.2 * PAN, atol=1e-12)


def run_and_wait_into(client, motion, start_in: float, into: float) -> int:
    """Send `motion` to start in `start_in` s and wait until `into` s into it; returns its start (ns)."""
    start_ns = now_ns(client) + int(start_in * 1e9)
    client.publish(trajectory_to_msg(motion, nanoseconds_to_time(start_ns)))
    wait_until(client.node, start_ns + int(into * 1e9))
    return start_ns


def test_a_replacement_stamped_at_the_running_motions_start_is_refused_and_the_motion_goes_on(driver, client):
    q0 = client.record.latest()[1]
    running = minimum_jerk(UR_JOINT_NAMES, q0, q0 + 0.6 * PAN, 2.0, 40)
    seen = len(driver.lines)
    start_ns = run_and_wait_into(client, running, 1.0, 1.0)
    replacement = minimum_jerk(UR_JOINT_NAMES, q0, q0 - 0.3 * PAN, 2.0, 40)
    client.publish(trajectory_to_msg(replacement, nanoseconds_to_time(start_ns)))
    wait_until(client.node, start_ns + int(2.3e9))
    stamps, positions, velocities = states_since(client, start_ns - int(0.2e9))
    assert_no_jump_and_no_overspeed(stamps, positions, velocities)
    expected, _, _ = sample(running.with_start_state(q0), (stamps - start_ns) * 1e-9)
    np.testing.assert_allclose(positions, expected, atol=1e-6)
    assert driver.wait_for_line(
        r"position jump of 0\.\d+ rad on shoulder_pan_joint .* takes over 1\.\d+ s after", timeout=30, after=seen
    )


def test_a_replacement_in_the_future_takes_over_from_the_running_motions_state(driver, client):
    q0 = client.record.latest()[1]
    running = minimum_jerk(UR_JOINT_NAMES, q0, q0 + 0.6 * PAN, 2.0, 40)
    start_ns = run_and_wait_into(client, running, 1.0, 0.2)
    takeover_ns = start_ns + int(1.0e9)  # 0.8 s after it is sent
    state = [x[0] for x in sample(running.with_start_state(q0), [1.0])]  # the running motion's (q, qd, qdd) then
    stop = JointTrajectoryData(
        UR_JOINT_NAMES, np.array([0.6]), (state[0] + 0.3 * state[1])[None], np.zeros((1, 6)), np.zeros((1, 6))
    )
    seen = len(driver.lines)
    client.publish(trajectory_to_msg(stop, nanoseconds_to_time(takeover_ns)))
    assert "starting in +0." in driver.wait_for_line("executing a trajectory", timeout=30, after=seen)
    wait_until(client.node, takeover_ns + int(0.9e9))
    stamps, positions, velocities = states_since(client, start_ns - int(0.2e9))
    assert_no_jump_and_no_overspeed(stamps, positions, velocities)
    before = stamps < takeover_ns
    expected, _, _ = sample(running.with_start_state(q0), (stamps[before] - start_ns) * 1e-9)
    np.testing.assert_allclose(positions[before], expected, atol=1e-6)
    executed = executed_motion(stop, 0.0, *state)  # quintic from the running state to the stop point
    expected, _, _ = sample(executed, (stamps[~before] - takeover_ns) * 1e-9)
    np.testing.assert_allclose(positions[~before], expected, atol=1e-6)
    np.testing.assert_allclose(positions[-1], stop.positions[0], atol=1e-12)


def still_trajectory(q0, count: int, spacing: float) -> JointTrajectory:
    """`count` points at q0, at rest (positions, velocities, accelerations), `spacing` s apart."""
    times = spacing * np.arange(1, count + 1)
    zeros = np.zeros((count, 6))
    return trajectory_to_msg(JointTrajectoryData(UR_JOINT_NAMES, times, np.tile(q0, (count, 1)), zeros, zeros))


def largest_stamp_gap_while(client, driver, msg, line: str) -> tuple[float, str]:
    """Publish `msg`; (the largest gap, s, between consecutive /joint_states stamps from then until
    0.3 s after the driver's line matching `line`, that line)."""
    seen = len(driver.lines)
    sent_ns = now_ns(client)
    client.publish(msg)
    answer = driver.wait_for_line(line, timeout=120, after=seen)
    wait_until(client.node, now_ns(client) + int(0.3e9))
    stamps, _, _ = states_since(client, sent_ns - int(0.05e9))
    assert len(stamps) >= 2
    return float(np.diff(stamps).max() * 1e-9), answer


def test_a_message_over_the_size_limit_is_refused_unread_and_joint_states_keep_coming(driver, client):
    q0 = client.record.latest()[1]
    msg = still_trajectory(q0, 100_000, 1e-4)  # 18 MB
    gap, line = largest_stamp_gap_while(client, driver, msg, "trajectory rejected: a message of")
    assert "at most 8.4 MB" in line
    assert gap <= MAX_STAMP_GAP, f"/joint_states stamps {gap:.3f} s apart while the driver refused the message"
    np.testing.assert_array_equal(client.record.latest()[1], q0)


def test_the_biggest_trajectory_accepted_is_checked_off_the_publishing_path(driver, client):
    q0 = client.record.latest()[1]
    msg = still_trajectory(q0, 30_000, 2e-4)  # 5.5 MB, parsed in the driver's child process
    gap, _ = largest_stamp_gap_while(client, driver, msg, "executing a trajectory of 30000 points")
    assert gap <= MAX_STAMP_GAP, f"/joint_states stamps {gap:.3f} s apart while the driver checked the trajectory"
    time.sleep(0.2)
    assert driver.alive
