"""tray_transport.model.trajectory_following: the FollowJointTrajectory protocol without ROS.

Tolerances as the JTC reads them (0 default, -1 none, > 0 bound; bad names and values refused
with their codes), the per-cycle verdicts against hand-computed errors, and the smooth stop
against its bounds and against the closed form of a single-joint stop.
"""

import math

import numpy as np
import pytest

from tray_transport.model.trajectory import sample
from tray_transport.model.trajectory_following import (
    Bounds,
    ExecutionMonitor,
    FollowError,
    GoalRefused,
    ToleranceEntry,
    check_joint_names,
    check_not_over,
    goal_time_tolerance_s,
    smooth_stop,
    tolerance_bounds,
)

JOINTS = ("a", "b", "c")


def test_tolerances_zero_keeps_the_default_minus_one_removes_positive_replaces():
    defaults = Bounds(np.array([0.1, 0.2, 0.3]), np.array([1.0, 2.0, 3.0]))
    entries = [ToleranceEntry("c", position=0.05, velocity=-1.0), ToleranceEntry("a", position=-1.0, velocity=0.0)]
    bounds = tolerance_bounds(entries, JOINTS, defaults, "path_tolerance")
    np.testing.assert_array_equal(bounds.position, [np.inf, 0.2, 0.05])
    np.testing.assert_array_equal(bounds.velocity, [1.0, 2.0, np.inf])
    np.testing.assert_array_equal(defaults.position, [0.1, 0.2, 0.3])  # the defaults are not changed


@pytest.mark.parametrize(
    "entries, code",
    [
        ([ToleranceEntry("z", position=0.1)], FollowError.INVALID_JOINTS),
        ([ToleranceEntry("a"), ToleranceEntry("a")], FollowError.INVALID_JOINTS),
        ([ToleranceEntry("a", position=-0.5)], FollowError.INVALID_GOAL),
        ([ToleranceEntry("b", velocity=math.nan)], FollowError.INVALID_GOAL),
        ([ToleranceEntry("b", acceleration=math.inf)], FollowError.INVALID_GOAL),
    ],
)
def test_bad_tolerances_are_refused_with_their_code(entries, code):
    with pytest.raises(GoalRefused) as refused:
        tolerance_bounds(entries, JOINTS, Bounds.unchecked(3), "goal_tolerance")
    assert refused.value.code is code
    assert str(refused.value).startswith(code.name + ": goal_tolerance")


def test_joint_names_and_old_stamps_are_refused_with_their_codes():
    check_joint_names(["c", "a", "b"], JOINTS)  # any order
    for names in (["a", "b"], ["a", "b", "c", "d"], ["a", "b", "b"], ["a", "b", "x"]):
        with pytest.raises(GoalRefused) as refused:
            check_joint_names(names, JOINTS)
        assert refused.value.code is FollowError.INVALID_JOINTS
    check_not_over(0.0, 1.0, 100.0)  # unstamped: never old
    check_not_over(99.5, 1.0, 100.0)  # still running
    with pytest.raises(GoalRefused) as refused:
        check_not_over(98.0, 1.0, 100.0)
    assert refused.value.code is FollowError.OLD_HEADER_TIMESTAMP
    assert goal_time_tolerance_s(0.0, 0.7) == 0.7 and goal_time_tolerance_s(0.2, 0.7) == 0.2
    with pytest.raises(GoalRefused):
        goal_time_tolerance_s(-0.1, 0.0)


def monitor(goal_time_tolerance=0.5):
    path = Bounds(np.array([0.01, np.inf, 0.01]), np.array([np.inf, np.inf, 0.1]))
    goal = Bounds(np.array([0.001, 0.001, 0.001]), np.full(3, np.inf))
    return ExecutionMonitor(JOINTS, 10.0, 12.0, path, goal, goal_time_tolerance)


def test_path_tolerance_is_checked_while_the_trajectory_runs_and_names_the_joint():
    m, zero = monitor(), np.zeros(3)
    assert m.check(9.0, [1.0, 0, 0], zero, zero, zero) is None  # before the start: nothing checked
    assert m.check(10.5, [0.009, 5.0, 0.0], [9.0, 9.0, 0.09], zero, zero) is None  # unbounded b, inside a and c
    verdict = m.check(11.0, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.2])
    assert verdict.code is FollowError.PATH_TOLERANCE_VIOLATED
    assert "c velocity error -0.200000 rad/s" in verdict.message and "1.000 s" in verdict.message


def test_goal_tolerance_after_the_end_waits_up_to_the_goal_time_tolerance():
    m, zero = monitor(0.5), np.zeros(3)
    off = np.array([0.0, 0.002, 0.0])
    assert m.check(12.0, zero, zero, off, zero) is None  # outside, within the goal time
    assert m.check(12.5, zero, zero, off, zero) is None
    verdict = m.check(12.51, zero, zero, off, zero)
    assert verdict.code is FollowError.GOAL_TOLERANCE_VIOLATED and "b position" in verdict.message
    assert m.check(12.2, zero, zero, off / 4, zero).succeeded
    # goal_time_tolerance 0: the JTC waits for the arm to come inside, however long.
    assert monitor(0.0).check(1e6, zero, zero, off, zero) is None


@pytest.mark.parametrize("v0, a0", [(1.5, 0.0), (-0.8, 3.0), (2.0, -12.0)])
def test_a_smooth_stop_reaches_rest_within_its_bounds(v0, a0):
    a_max, j_max = 10.0, 200.0
    q0 = np.array([0.3, -1.0])
    stop = smooth_stop(("x", "y"), q0, [v0, 0.0], [a0, 0.0], a_max, j_max)
    assert stop.times[0] == 0.0
    np.testing.assert_allclose(stop.positions[0], q0)
    np.testing.assert_allclose(stop.velocities[0], [v0, 0.0], atol=1e-12)
    np.testing.assert_array_equal(stop.velocities[-1], 0.0)
    # The motion as the controller interpolates it, densely: bounded acceleration (the larger of the
    # bound and the state's own) and jerk.
    t = np.linspace(0.0, stop.duration, 4000)
    _, qd, qdd = sample(stop, t)
    assert np.abs(qdd[:, 0]).max() <= max(a_max, abs(a0)) * 1.001
    jerk = np.diff(qdd[:, 0]) / np.diff(t)
    assert np.abs(jerk).max() <= j_max * 1.05
    np.testing.assert_allclose(qd[:, 1], 0.0, atol=1e-12)
    # Displacement = the integral of the velocity (trapezoid on the dense samples).
    travelled = np.sum((qd[1:, 0] + qd[:-1, 0]) / 2 * np.diff(t))
    assert stop.positions[-1, 0] - q0[0] == pytest.approx(travelled, abs=1e-5)


def test_a_stop_from_cruise_takes_the_closed_form_time():
    # From v0 at zero acceleration, a time-optimal stop under (a_max, j_max) with v0 > a_max^2 / j_max:
    # jerk to -a_max, hold, jerk back: T = v0 / a_max + a_max / j_max.
    v0, a_max, j_max = 2.0, 10.0, 200.0
    stop = smooth_stop(("x",), [0.0], [v0], [0.0], a_max, j_max, period=1e-4)
    assert stop.duration == pytest.approx(v0 / a_max + a_max / j_max, abs=2e-4)
    # Distance: v0 T / 2 by the symmetry of the deceleration profile.
    assert stop.positions[-1, 0] == pytest.approx(v0 * (v0 / a_max + a_max / j_max) / 2, abs=1e-6)


def test_a_stop_from_hard_acceleration_stays_inside_the_velocity_limit():
    # 2.9 rad/s and still accelerating at 40 rad/s^2: at 200 rad/s^3 the speed would grow by 4 rad/s before
    # the acceleration is gone; the jerk is raised so the stop stays under the 3.14 rad/s limit.
    stop = smooth_stop(("x",), [0.0], [2.9], [40.0], 10.0, 200.0, velocity_limit=[3.14])
    t = np.linspace(0.0, stop.duration, 4000)
    _, qd, _ = sample(stop, t)
    assert np.abs(qd).max() <= 3.14
    np.testing.assert_array_equal(stop.velocities[-1], 0.0)
    assert smooth_stop(("x",), [0.0], [2.9], [40.0], 10.0, 200.0).velocities.max() > 3.14  # without: over
