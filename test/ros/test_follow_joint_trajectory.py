"""The mock driver's FollowJointTrajectory over DDS, as a MoveIt-style client uses ur_robot_driver's.

Each test sends goals from the test's node to a mock driver in its own process and checks the
result against what the arm did on joint_states: success at the goal, each rejection code with
the arm unmoved, cancel stopping the arm with the smooth stop's bounded acceleration and jerk,
path and goal tolerances broken by the driver's simulated disturbance (position_disturbance,
an offset of the measured joint positions), and a goal preempted by a newer one.
"""

import time

import numpy as np
import pytest
from action_msgs.msg import GoalStatus
from builtin_interfaces.msg import Duration
from control_msgs.action import FollowJointTrajectory
from control_msgs.msg import JointTolerance

from helpers.ros import NodeProcess
from tray_transport.model.description import UR_JOINT_NAMES
from tray_transport.model.trajectory import minimum_jerk, sample
from tray_transport.model.trajectory_following import FollowError
from tray_transport.ros.action_client import ThreadSafeActionClient
from tray_transport.ros.conversions import nanoseconds_to_time, seconds_to_duration, trajectory_to_msg
from tray_transport.ros.driver_client import DriverClient, set_node_parameters, wait_until

ACTION = "/scaled_joint_trajectory_controller/follow_joint_trajectory"
DEADLINE = 60.0
STOP_ACCELERATION, STOP_JERK = 10.0, 200.0  # config/mock_ur5e_driver.yaml's smooth stop
ACCELERATION_LIMIT = 40.0


@pytest.fixture(scope="module")
def driver():
    process = NodeProcess.module("tray_transport.ros.mock_ur5e_driver_node")
    process.wait_for_line("mock ur5e driver up", timeout=60)
    yield process
    assert process.stop() == 0, "the driver did not exit cleanly on SIGINT"


@pytest.fixture(scope="module")
def client(driver, ros_node):
    client = DriverClient(ros_node)
    client.wait_for_joint_state(timeout=60)
    return client


@pytest.fixture(scope="module")
def action(client):
    action = ThreadSafeActionClient(client.node, FollowJointTrajectory, ACTION)
    assert action.wait_for_server(timeout_sec=DEADLINE)
    return action


def wait(future, what):
    deadline = time.monotonic() + DEADLINE
    while not future.done():
        assert time.monotonic() < deadline, f"no {what} within {DEADLINE} s"
        time.sleep(0.01)
    return future.result()


def move_goal(q_from, delta, duration, stamp_ns=0, joint_names=UR_JOINT_NAMES) -> FollowJointTrajectory.Goal:
    """A minimum-jerk move by `delta` (rad) over `duration` s; points at t > 0 (the JTC starts from its state)."""
    plan = minimum_jerk(joint_names, q_from, np.asarray(q_from) + delta, duration, 25)
    goal = FollowJointTrajectory.Goal()
    goal.trajectory = trajectory_to_msg(plan, nanoseconds_to_time(stamp_ns) if stamp_ns else None)
    return goal


def stamped_move(client, q_from, delta, duration, start_in=1.5):
    """(goal, its start time in ns): stamped `start_in` s ahead, so that its timing is known on a loaded machine."""
    start_ns = client.node.get_clock().now().nanoseconds + int(start_in * 1e9)
    return move_goal(q_from, delta, duration, stamp_ns=start_ns), start_ns


def send(action, goal, feedback=None):
    """(goal handle, result future or None when rejected)."""
    handle = wait(action.send_goal_async(goal, feedback_callback=feedback), "goal response")
    return handle, (handle.get_result_async() if handle.accepted else None)


def at_rest(client, settle=0.3):
    """Wait until the arm has been still for `settle` s; its position then."""
    deadline = time.monotonic() + DEADLINE
    while time.monotonic() < deadline:
        latest, _ = client.record.latest()
        stamps, _, velocities = client.record.between(latest - int(settle * 1e9), latest)
        if len(stamps) > 10 and not np.any(velocities):
            return client.record.latest()[1]
        time.sleep(0.05)
    pytest.fail("the arm did not come to rest")


def test_the_cores_error_codes_are_the_actions_constants():
    for code in FollowError:
        assert getattr(FollowJointTrajectory.Result, code.name) == code.value


def test_a_goal_is_executed_with_feedback_and_succeeds_at_its_end(client, action):
    q0 = at_rest(client)
    delta = np.array([0.2, -0.1, 0.15, 0.05, -0.1, 0.2])
    goal = move_goal(q0, delta, 1.0)
    goal.path_tolerance = [JointTolerance(name=n, position=0.01, velocity=0.05) for n in UR_JOINT_NAMES]
    goal.goal_tolerance = [JointTolerance(name=n, position=1e-6) for n in UR_JOINT_NAMES]
    feedback = []
    handle, result = send(action, goal, lambda f: feedback.append(f.feedback))
    assert handle.accepted
    answer = wait(result, "result")
    assert answer.status == GoalStatus.STATUS_SUCCEEDED, answer.result.error_string
    assert answer.result.error_code == FollowJointTrajectory.Result.SUCCESSFUL
    np.testing.assert_allclose(at_rest(client), q0 + delta, atol=1e-9)
    # Feedback while moving (20 Hz over 1 s), its desired on the plan, actual as measured, error the difference.
    assert len(feedback) >= 5, f"{len(feedback)} feedback messages over a 1 s motion"
    for message in feedback:
        assert list(message.joint_names) == list(UR_JOINT_NAMES)
        desired, actual = np.array(message.desired.positions), np.array(message.actual.positions)
        np.testing.assert_allclose(np.array(message.error.positions), desired - actual, atol=1e-12)
        assert message.header.stamp.sec > 0
    moving = [m for m in feedback if np.any(np.abs(m.desired.velocities) > 1e-3)]
    assert moving, "no feedback while the arm moved"


@pytest.mark.parametrize(
    "case, code",
    [
        ("unknown joint", "INVALID_JOINTS"),
        ("missing joint", "INVALID_JOINTS"),
        ("stamp in the past", "OLD_HEADER_TIMESTAMP"),
        ("over the velocity limit", "INVALID_GOAL"),
        ("negative tolerance", "INVALID_GOAL"),
    ],
)
def test_a_goal_that_fails_the_checks_is_rejected_with_its_code_logged_and_the_arm_stays(
    driver, client, action, case, code
):
    q0 = at_rest(client)
    if case == "unknown joint":
        goal = move_goal(q0, 0.1, 1.0, joint_names=(*UR_JOINT_NAMES[:5], "gripper_joint"))
    elif case == "missing joint":
        goal = move_goal(q0[:5], 0.1, 1.0, joint_names=UR_JOINT_NAMES[:5])
    elif case == "stamp in the past":
        goal = move_goal(q0, 0.1, 1.0, stamp_ns=client.node.get_clock().now().nanoseconds - int(5e9))
    elif case == "over the velocity limit":
        goal = move_goal(q0, np.array([3.0, 0, 0, 0, 0, 0]), 0.5)  # 11 rad/s peak; the UR5e's base: 3.14
    else:
        goal = move_goal(q0, 0.1, 1.0)
        goal.path_tolerance = [JointTolerance(name=UR_JOINT_NAMES[0], position=-0.5)]
    before = len(driver.lines)
    handle, _ = send(action, goal)
    assert not handle.accepted
    line = driver.wait_for_line(rf"goal rejected \({code}\): ", timeout=30, after=before)
    assert len(line) > 40  # the reason follows the code
    time.sleep(0.5)
    np.testing.assert_allclose(at_rest(client), q0, atol=1e-12)


def test_cancel_stops_the_arm_smoothly_before_the_goal(client, action):
    q0 = at_rest(client)
    delta = np.array([1.2, 0.0, 0.0, 0.0, 0.0, -1.2])
    goal, start_ns = stamped_move(client, q0, delta, 2.5)
    handle, result = send(action, goal)
    assert handle.accepted
    wait_until(client.node, start_ns + int(1.2e9))  # mid-motion: ~ the peak speed, 0.9 rad/s
    cancel_sent_ns = client.node.get_clock().now().nanoseconds
    wait(handle.cancel_goal_async(), "cancel response")
    answer = wait(result, "result")
    assert answer.status == GoalStatus.STATUS_CANCELED
    assert "stopped smoothly" in answer.result.error_string
    q_end = at_rest(client)
    moved = delta != 0
    assert np.all(np.abs(q_end - q0)[moved] < np.abs(delta[moved]) - 0.05), "the arm went (almost) to the goal"
    stamps, _, velocities = client.record.between(cancel_sent_ns - int(0.5e9), cancel_sent_ns + int(3e9))
    # Mean accelerations over each interval between states (a cycle the loaded machine skipped makes one
    # longer): each is bounded by the peak acceleration; two adjacent means differ by at most the peak jerk
    # times half their span.
    steps = np.diff(stamps)[:, None] * 1e-9
    accelerations = np.diff(velocities, axis=0) / steps
    jerks = np.diff(accelerations, axis=0) / ((steps[:-1] + steps[1:]) / 2)
    # The motion it replaced accelerates below 1 rad/s^2 (minimum jerk), so the stop's bounds hold throughout.
    assert np.abs(accelerations).max() <= STOP_ACCELERATION * 1.001
    assert np.abs(jerks).max() <= STOP_JERK * 1.01
    assert np.abs(velocities[:10]).max() > 0.3, "the arm was not moving when canceled"
    np.testing.assert_array_equal(velocities[-10:], 0.0)


def set_disturbance(client, values):
    set_node_parameters(client.node, "/mock_ur5e_driver", {"position_disturbance": [float(v) for v in values]})


def test_a_push_beyond_the_path_tolerance_aborts_the_goal_and_stops_the_arm(client, action):
    q0 = at_rest(client)
    delta = np.array([0.0, 0.0, 0.0, 0.0, 0.8, 0.8])
    goal, start_ns = stamped_move(client, q0, delta, 2.0)
    goal.path_tolerance = [JointTolerance(name=n, position=0.02) for n in UR_JOINT_NAMES]
    handle, result = send(action, goal)
    assert handle.accepted
    try:
        wait_until(client.node, start_ns + int(0.8e9))
        set_disturbance(client, [0.0, 0.0, 0.03, 0.0, 0.0, 0.0])  # the elbow pushed by 0.03 rad
        answer = wait(result, "result")
    finally:
        set_disturbance(client, [0.0] * 6)
    assert answer.status == GoalStatus.STATUS_ABORTED
    assert answer.result.error_code == FollowJointTrajectory.Result.PATH_TOLERANCE_VIOLATED
    assert "elbow_joint position error" in answer.result.error_string
    q_end = at_rest(client)
    assert np.all(np.abs(q_end - q0)[4:] < 0.75), "the arm was not stopped on the violation"


def test_a_push_beyond_the_goal_tolerance_fails_after_the_goal_time_tolerance(client, action):
    q0 = at_rest(client)
    delta = np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.0])
    push = 0.02
    set_disturbance(client, [push, 0.0, 0.0, 0.0, 0.0, 0.0])
    try:
        goal = move_goal(q0, delta, 0.8)
        goal.path_tolerance = [JointTolerance(name=UR_JOINT_NAMES[0], position=-1.0)]  # no path bound
        goal.goal_tolerance = [JointTolerance(name=UR_JOINT_NAMES[0], position=push / 2)]
        goal.goal_time_tolerance = Duration(sec=0, nanosec=300_000_000)
        handle, result = send(action, goal)
        assert handle.accepted
        answer = wait(result, "result")
        q_end = at_rest(client)
    finally:
        set_disturbance(client, [0.0] * 6)
    assert answer.status == GoalStatus.STATUS_ABORTED
    assert answer.result.error_code == FollowJointTrajectory.Result.GOAL_TOLERANCE_VIOLATED
    assert "goal_time_tolerance 0.3 s" in answer.result.error_string
    # The commanded motion went to its end: measured there, the push included.
    np.testing.assert_allclose(q_end, q0 + delta + [push, 0, 0, 0, 0, 0], atol=1e-9)

    # The same goal with a goal tolerance wider than the push succeeds.
    set_disturbance(client, [push, 0.0, 0.0, 0.0, 0.0, 0.0])
    try:
        goal = move_goal(q_end - [push, 0, 0, 0, 0, 0], -delta, 0.8)
        goal.goal_tolerance = [JointTolerance(name=UR_JOINT_NAMES[0], position=2 * push)]
        goal.goal_time_tolerance = seconds_to_duration(0.3)
        _, result = send(action, goal)
        answer = wait(result, "result")
    finally:
        set_disturbance(client, [0.0] * 6)
    assert answer.status == GoalStatus.STATUS_SUCCEEDED, answer.result.error_string


def test_a_newer_goal_preempts_the_running_one(client, action):
    q0 = at_rest(client)
    goal, start_ns = stamped_move(client, q0, np.full(6, 0.3), 3.0)
    first, first_result = send(action, goal)
    assert first.accepted
    wait_until(client.node, start_ns + int(0.8e9))
    # The second goal takes over at its stamp, 0.5 s ahead, from where the first puts the arm then: its
    # checks see the same motion however late this process runs (an unstamped goal from the state read
    # here met an arm that had moved on by the time it took over, on a loaded machine).
    takeover_ns = client.node.get_clock().now().nanoseconds + int(0.5e9)
    first_plan = minimum_jerk(UR_JOINT_NAMES, q0, q0 + np.full(6, 0.3), 3.0, 25)
    (q_then,), _, _ = sample(first_plan, [(takeover_ns - start_ns) * 1e-9])
    target = q0 + np.full(6, -0.1)
    second, second_result = send(action, move_goal(q_then, target - q_then, 2.0, stamp_ns=takeover_ns))
    assert second.accepted
    preempted = wait(first_result, "first result")
    assert preempted.status == GoalStatus.STATUS_ABORTED
    assert preempted.result.error_code == FollowJointTrajectory.Result.INVALID_GOAL
    assert "preempted" in preempted.result.error_string
    assert wait(second_result, "second result").status == GoalStatus.STATUS_SUCCEEDED
    np.testing.assert_allclose(at_rest(client), target, atol=1e-9)
