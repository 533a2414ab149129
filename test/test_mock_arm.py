"""The mock arm's execution semantics, without ROS."""

import numpy as np
import pytest

from tray_transport.description import UR_JOINT_NAMES
from tray_transport.mock_arm import MockArm
from tray_transport.trajectory import TrajectoryRejected, minimum_jerk, sample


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
