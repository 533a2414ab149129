"""The mock arm's execution semantics, without ROS."""

import numpy as np
import pytest

from tray_transport.model.description import UR_JOINT_NAMES
from tray_transport.model.trajectory import JointTrajectoryData, TrajectoryRejected, minimum_jerk, sample
from tray_transport.sim.mock_arm import MockArm


def test_arm_holds_then_follows_then_holds_the_goal():
    start, goal = np.zeros(6), np.linspace(0.1, 0.6, 6)
    arm = MockArm(UR_JOINT_NAMES, start)
    seen = []
    arm.add_observer(lambda t, q, qd, qdd: seen.append(t))
    trajectory = minimum_jerk(UR_JOINT_NAMES, start, goal, 1.0, 20)
    arm.submit(trajectory, start_time=2.0, now=1.5)
    q, qd, _ = arm.report(1.9)
    np.testing.assert_allclose(q, start)
    expected = sample(trajectory.with_start_state(start), [0.37])[0][0]
    np.testing.assert_allclose(arm.report(2.37)[0], expected, atol=1e-12)
    assert arm.executing(2.5)
    np.testing.assert_allclose(arm.report(3.5)[0], goal, atol=1e-12)
    assert not arm.executing(3.6)
    np.testing.assert_allclose(arm.report(10.0)[0], goal, atol=1e-12)
    assert seen == [1.9, 2.37, 3.5, 10.0]


def test_rejected_trajectory_leaves_the_arm_where_it_was():
    start = np.zeros(6)
    arm = MockArm(UR_JOINT_NAMES, start, -np.pi * np.ones(6), np.pi * np.ones(6), np.pi * np.ones(6))
    with pytest.raises(TrajectoryRejected, match="velocity limit"):
        arm.submit(minimum_jerk(UR_JOINT_NAMES, start, np.ones(6) * 2.5, 0.5, 10), 0.0, 0.0)
    with pytest.raises(TrajectoryRejected, match="already over"):
        arm.submit(minimum_jerk(UR_JOINT_NAMES, start, np.ones(6) * 0.1, 0.5, 10), 0.0, 5.0)
    np.testing.assert_allclose(arm.state(1.0)[0], start)


def test_a_new_trajectory_takes_over_from_the_running_state():
    start = np.zeros(6)
    arm = MockArm(UR_JOINT_NAMES, start)
    first = minimum_jerk(UR_JOINT_NAMES, start, np.ones(6), 2.0, 20)
    arm.submit(first, 0.0, 0.0)
    handover = arm.state(1.0)
    second = minimum_jerk(UR_JOINT_NAMES, np.ones(6), -np.ones(6), 1.0, 20)
    arm.submit(second, 1.0, 1.0)
    q, qd, qdd = arm.state(1.0)
    for got, want in zip((q, qd, qdd), handover):
        np.testing.assert_allclose(got, want, atol=1e-12)  # continuous at the hand-over
    np.testing.assert_allclose(arm.state(2.5)[0], -np.ones(6), atol=1e-12)


PAN = np.eye(6)[0]
LIMITS = (-2 * np.pi * np.ones(6), 2 * np.pi * np.ones(6), np.pi * np.ones(6), 40.0 * np.ones(6))


def test_a_late_trajectory_takes_over_now_from_the_arms_state():
    start = np.zeros(6)
    arm = MockArm(UR_JOINT_NAMES, start, *LIMITS)
    arm.report(2.0)
    late = JointTrajectoryData(
        UR_JOINT_NAMES, np.array([1.0, 2.0]), np.outer([0.1, 0.2], PAN), np.outer([0.1, 0.0], PAN)
    )
    takeover = arm.submit(late, start_time=1.7, now=2.0)  # stamped 0.3 s ago
    assert takeover.takeover_time == 2.0
    np.testing.assert_array_equal(arm.report(2.0)[0], start)  # no step at the takeover
    np.testing.assert_allclose(arm.report(3.0)[0], sample(late, [1.3])[0][0], atol=1e-12)  # then on its own clock
    np.testing.assert_allclose(arm.report(4.0)[0], 0.2 * PAN, atol=1e-12)


def test_a_replacement_stamped_at_the_running_start_is_refused_and_the_motion_goes_on():
    start = np.zeros(6)
    arm = MockArm(UR_JOINT_NAMES, start, *LIMITS)
    running = minimum_jerk(UR_JOINT_NAMES, start, 0.6 * PAN, 2.0, 40)
    arm.submit(running, 0.0, 0.0)
    arm.report(1.0)
    replacement = minimum_jerk(UR_JOINT_NAMES, start, -0.3 * PAN, 2.0, 40)
    with pytest.raises(TrajectoryRejected, match=r"position jump of 0\.4\d+ rad on shoulder_pan_joint"):
        arm.submit(replacement, 0.0, 1.0)  # at 1 s it would be at -0.15 rad, the arm at +0.3 rad
    np.testing.assert_allclose(arm.report(1.5)[0], sample(running.with_start_state(start), [1.5])[0][0], atol=1e-12)


def test_a_replacement_is_checked_from_the_running_motions_state_at_its_takeover():
    start = np.zeros(6)
    arm = MockArm(UR_JOINT_NAMES, start, *LIMITS)
    arm.submit(minimum_jerk(UR_JOINT_NAMES, start, 0.6 * PAN, 2.0, 40), 0.0, 0.0)
    q, qd, _ = arm.sample_at(1.0)  # 0.3 rad, 0.5625 rad/s
    # Positions only: the first segment is linear, its velocity steps from 0.5625 rad/s at once.
    linear_stop = JointTrajectoryData(UR_JOINT_NAMES, np.array([0.5]), (q + 0.1 * PAN)[None])
    with pytest.raises(TrajectoryRejected, match=r"acceleration limit exceeded .* velocity step of 0\.36"):
        arm.prepare(linear_stop, 1.0, 1.0)
    cubic_stop = JointTrajectoryData(UR_JOINT_NAMES, np.array([0.5]), (q + 0.1 * PAN)[None], np.zeros((1, 6)))
    takeover = arm.prepare(cubic_stop, 1.0, 1.0)
    assert arm.commit(takeover)
    for got, want in zip(arm.state(1.0), (q, qd)):
        np.testing.assert_allclose(got, want, atol=1e-12)  # continuous at the takeover
    np.testing.assert_allclose(arm.state(2.0)[0], q + 0.1 * PAN, atol=1e-12)


def test_a_takeover_the_arm_has_run_past_is_not_installed():
    start = np.zeros(6)
    arm = MockArm(UR_JOINT_NAMES, start, *LIMITS)
    move = minimum_jerk(UR_JOINT_NAMES, start, 0.1 * PAN, 1.0, 10)
    takeover = arm.prepare(move, 1.0, 1.0)
    other = arm.prepare(move, 2.0, 2.0)
    arm.report(1.5)  # the checks took too long: the arm reported past 1 s as still
    assert not arm.commit(takeover)
    np.testing.assert_array_equal(arm.report(1.9)[0], start)
    assert arm.commit(other)


def test_a_takeover_prepared_before_another_was_accepted_is_not_installed():
    start = np.zeros(6)
    arm = MockArm(UR_JOINT_NAMES, start, *LIMITS)
    move = minimum_jerk(UR_JOINT_NAMES, start, 0.1 * PAN, 1.0, 10)
    first, second = arm.prepare(move, 1.0, 1.0), arm.prepare(move, 1.5, 1.5)
    assert arm.commit(first)
    assert not arm.commit(second)  # it was checked from a state the first one has changed
