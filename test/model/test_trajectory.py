"""The JTC's interpolation (closed forms at the knots, continuity), its acceptance checks, and the
motion it executes from the arm's state at the takeover, checked against the limits."""

import numpy as np
import pytest

from tray_transport.model.description import UR_JOINT_NAMES
from tray_transport.model.trajectory import (
    MAX_TRAJECTORY_POINTS,
    Interpolant,
    JointTrajectoryData,
    TrajectoryRejected,
    check_motion,
    executed_motion,
    minimum_jerk,
    sample,
    validate,
)

LOWER, UPPER = -2 * np.pi * np.ones(6), 2 * np.pi * np.ones(6)
VELOCITY = np.pi * np.ones(6)


def random_trajectory(rng, order, n_points=6):
    times = np.cumsum(rng.uniform(0.1, 0.4, n_points))
    positions = rng.uniform(-1, 1, (n_points, 6))
    velocities = rng.uniform(-1, 1, (n_points, 6)) if order != "linear" else None
    accelerations = rng.uniform(-3, 3, (n_points, 6)) if order == "quintic" else None
    if velocities is not None:
        velocities[-1] = 0.0
    return JointTrajectoryData(UR_JOINT_NAMES, times, positions, velocities, accelerations)


@pytest.mark.parametrize("order", ["linear", "cubic", "quintic"])
def test_interpolation_passes_through_every_point_with_its_derivatives(order):
    trajectory = random_trajectory(np.random.default_rng(0), order)
    q, qd, qdd = sample(trajectory, trajectory.times[:-1])
    np.testing.assert_allclose(q, trajectory.positions[:-1], atol=1e-12)
    if order != "linear":
        np.testing.assert_allclose(qd, trajectory.velocities[:-1], atol=1e-9)
    if order == "quintic":
        np.testing.assert_allclose(qdd, trajectory.accelerations[:-1], atol=1e-7)
    # 1 ns before each knot the previous piece has (nearly) reached it: the pieces join.
    # Tolerances are 1 ns times the largest rate of change in these random segments.
    left = trajectory.times[1:] - 1e-9
    q_left, qd_left, _ = sample(trajectory, left)
    np.testing.assert_allclose(q_left, trajectory.positions[1:], atol=1e-7)
    if order != "linear":
        np.testing.assert_allclose(qd_left, trajectory.velocities[1:], atol=1e-5)


def test_quintic_velocity_and_acceleration_are_the_derivatives_of_position():
    trajectory = random_trajectory(np.random.default_rng(1), "quintic")
    t = np.linspace(trajectory.times[0] + 0.01, trajectory.times[-1] - 0.01, 50)
    h = 1e-6
    q_plus, qd_plus, _ = sample(trajectory, t + h)
    q_minus, qd_minus, _ = sample(trajectory, t - h)
    _, qd, qdd = sample(trajectory, t)
    np.testing.assert_allclose((q_plus - q_minus) / (2 * h), qd, atol=1e-6)
    np.testing.assert_allclose((qd_plus - qd_minus) / (2 * h), qdd, atol=1e-4)


@pytest.mark.parametrize("order", ["linear", "cubic", "quintic", "one point"])
def test_the_interpolant_samples_one_time_as_sample_does(order):
    rng = np.random.default_rng(2)
    trajectory = random_trajectory(rng, "quintic" if order == "one point" else order, 1 if order == "one point" else 6)
    interpolant = Interpolant(trajectory)
    # Before the first point, on and between the knots, and after the end.
    times = np.concatenate(
        [[-0.5, 0.0], trajectory.times, rng.uniform(0.0, trajectory.duration, 40), [trajectory.duration + 1.0]]
    )
    q, qd, qdd = sample(trajectory, times)
    for k, t in enumerate(times):
        q_at, qd_at, qdd_at = interpolant.at(float(t))
        np.testing.assert_allclose(q_at, q[k], rtol=0, atol=1e-12)
        np.testing.assert_allclose(qd_at, qd[k], rtol=0, atol=1e-10)
        np.testing.assert_allclose(qdd_at, qdd[k], rtol=0, atol=1e-8)


def test_minimum_jerk_is_the_closed_form_profile():
    start, goal = np.zeros(6), np.linspace(0.1, 0.6, 6)
    trajectory = minimum_jerk(UR_JOINT_NAMES, start, goal, 2.0, 40).with_start_state(start)
    q, qd, _ = sample(trajectory, np.array([1.0, 2.0]))
    np.testing.assert_allclose(q[0], 0.5 * goal, atol=1e-12)  # s(1/2) = 1/2
    np.testing.assert_allclose(qd[0], 1.875 * goal / 2.0, atol=1e-12)  # s'(1/2) = 15/8
    np.testing.assert_allclose(q[1], goal, atol=1e-12)


def reject(trajectory, match, **limits):
    with pytest.raises(TrajectoryRejected, match=match):
        validate(trajectory, UR_JOINT_NAMES, **limits)


def test_controller_checks_reject_what_the_jtc_rejects():
    good = minimum_jerk(UR_JOINT_NAMES, np.zeros(6), 0.2 * np.ones(6), 1.0, 10)
    validate(good, UR_JOINT_NAMES, LOWER, UPPER, VELOCITY)

    reject(JointTrajectoryData(UR_JOINT_NAMES[:5], good.times, good.positions[:, :5]), "joint count")
    renamed = ("elbow",) + UR_JOINT_NAMES[1:]
    reject(JointTrajectoryData(renamed, good.times, good.positions), "unknown joints")
    reject(JointTrajectoryData(UR_JOINT_NAMES, np.empty(0), np.empty((0, 6))), "empty")
    times = good.times.copy()
    times[3] = times[2]
    reject(JointTrajectoryData(UR_JOINT_NAMES, times, good.positions, good.velocities), "strictly increasing")
    moving = good.velocities.copy()
    moving[-1, 2] = 0.1
    reject(JointTrajectoryData(UR_JOINT_NAMES, good.times, good.positions, moving), "nonzero velocity")
    nan = good.positions.copy()
    nan[4, 1] = np.nan
    reject(JointTrajectoryData(UR_JOINT_NAMES, good.times, nan), "non-finite")


def test_joint_limits_are_checked_along_the_interpolated_motion():
    elbow_limited_upper = UPPER.copy()
    elbow_limited_upper[2] = np.pi
    too_far = minimum_jerk(UR_JOINT_NAMES, np.zeros(6), [0, 0, 3.3, 0, 0, 0], 3.0, 10)
    reject(too_far, "position limit exceeded on elbow_joint", lower=LOWER, upper=elbow_limited_upper)
    too_fast = minimum_jerk(UR_JOINT_NAMES, np.zeros(6), [0, 0, 0, 2.0, 0, 0], 0.5, 10)
    reject(too_fast, "velocity limit exceeded on wrist_1_joint", lower=LOWER, upper=UPPER, velocity_limit=VELOCITY)


def test_joints_may_come_in_any_order():
    good = minimum_jerk(UR_JOINT_NAMES, np.zeros(6), np.arange(6) * 0.1, 1.0, 10)
    order = [5, 3, 1, 0, 2, 4]
    shuffled = JointTrajectoryData(
        tuple(UR_JOINT_NAMES[i] for i in order),
        good.times,
        good.positions[:, order],
        good.velocities[:, order],
        good.accelerations[:, order],
    )
    validate(shuffled, UR_JOINT_NAMES, LOWER, UPPER, VELOCITY)
    np.testing.assert_allclose(shuffled.reordered(UR_JOINT_NAMES).positions, good.positions)


# The motion as executed from the arm's state at the takeover (Jazzy's Trajectory::sample) ------------------------
PAN = np.eye(6)[0]


def test_from_a_held_state_the_controller_interpolates_to_the_first_point():
    q0 = np.zeros(6)
    move = minimum_jerk(UR_JOINT_NAMES, q0, 0.3 * PAN, 1.0, 10)
    executed = executed_motion(move, 0.0, q0)
    expected = move.with_start_state(q0)
    np.testing.assert_array_equal(executed.times, expected.times)
    np.testing.assert_array_equal(executed.positions, expected.positions)


def test_a_first_point_at_time_zero_away_from_the_arm_is_a_jump():
    q0 = np.zeros(6)
    jump = JointTrajectoryData(UR_JOINT_NAMES, np.array([0.0]), (q0 + PAN)[None])
    with pytest.raises(TrajectoryRejected, match=r"position jump of 1 rad on shoulder_pan_joint .* time_from_start 0"):
        executed_motion(jump, 0.0, q0)
    there = minimum_jerk(UR_JOINT_NAMES, q0, PAN, 1.0, 10).with_start_state(q0 + 0.5e-6 * PAN)  # within tolerance
    executed = executed_motion(there, 0.0, q0)
    np.testing.assert_array_equal(executed.positions, there.positions)


@pytest.mark.parametrize("order", ["linear", "cubic", "quintic"])
def test_a_late_takeover_past_the_first_point_runs_on_the_trajectorys_clock_if_the_arm_is_there(order):
    trajectory = random_trajectory(np.random.default_rng(3), order)
    lateness = 0.5 * (trajectory.times[1] + trajectory.times[2])  # inside the second segment
    q, qd, qdd = (x[0] for x in sample(trajectory, [lateness]))
    executed = executed_motion(trajectory, lateness, q, qd, qdd)
    # The remaining piece of a segment is the same polynomial: the motion is the trajectory's own, shifted.
    tau = np.linspace(0.0, trajectory.duration - lateness, 200)
    for got, want in zip(sample(executed, tau), sample(trajectory, tau + lateness)):
        np.testing.assert_allclose(got, want, atol=1e-9)
    with pytest.raises(TrajectoryRejected, match=r"position jump .* takes over 0\.\d+ s after its start"):
        executed_motion(trajectory, lateness, q + 2e-6 * PAN, qd, qdd)


def test_a_late_takeover_before_the_first_point_leaves_less_time_to_reach_it():
    q0 = np.zeros(6)
    stop = JointTrajectoryData(
        UR_JOINT_NAMES, np.array([1.0, 2.0]), np.outer([0.1, 0.2], PAN), np.outer([0.1, 0.0], PAN)
    )
    executed = executed_motion(stop, 0.3, q0, 0.05 * PAN)
    np.testing.assert_allclose(executed.times, [0.0, 0.7, 1.7])
    np.testing.assert_array_equal(executed.velocities[0], 0.05 * PAN)
    # Cubic Hermite over 0.7 s from (0, 0.05) to (0.1, 0.1) rad, rad/s on the pan joint: its closed form at 0.35 s.
    h, p0, v0, p1, v1 = 0.7, 0.0, 0.05, 0.1, 0.1
    q_mid = (p0 + p1) / 2 + h * (v0 - v1) / 8
    np.testing.assert_allclose(sample(executed, [0.35])[0][0, 0], q_mid, atol=1e-12)
    np.testing.assert_allclose(sample(executed, [1.2])[0], sample(stop, [1.5])[0], atol=1e-12)


def test_a_segment_shorter_than_a_sample_is_checked():
    q0 = np.zeros(6)
    spike = JointTrajectoryData(UR_JOINT_NAMES, np.array([0.5011, 0.5014, 0.5017]), np.outer([0.0, 0.01, 0.0], PAN))
    with pytest.raises(TrajectoryRejected, match=r"velocity limit exceeded on shoulder_pan_joint: 33\.33"):
        check_motion(executed_motion(spike, 0.0, q0), LOWER, UPPER, VELOCITY)


def test_the_acceleration_limit_holds_along_the_motion_closed_form():
    # A minimum-jerk move of D rad over T s peaks at (10 / sqrt 3) D / T^2 rad/s^2.
    q0 = np.zeros(6)
    limit = 40.0 * np.ones(6)
    for duration, refused in ((0.20, True), (0.25, False)):  # 0.3 rad: peaks of 43.3 and 27.7 rad/s^2
        move = executed_motion(minimum_jerk(UR_JOINT_NAMES, q0, 0.3 * PAN, duration, 50), 0.0, q0)
        if refused:
            with pytest.raises(
                TrajectoryRejected, match=r"acceleration limit exceeded on shoulder_pan_joint: 43\.3\d* rad"
            ):
                check_motion(move, LOWER, UPPER, VELOCITY, limit)
        else:
            check_motion(move, LOWER, UPPER, VELOCITY, limit)


def test_a_velocity_step_counts_as_step_over_one_control_cycle():
    q0 = np.zeros(6)
    limit = 40.0 * np.ones(6)  # 0.08 rad/s in one 2 ms cycle
    for speed, refused in ((0.079, False), (0.081, True)):
        ramp = executed_motion(JointTrajectoryData(UR_JOINT_NAMES, np.array([1.0]), (speed * PAN)[None]), 0.0, q0)
        if refused:
            with pytest.raises(TrajectoryRejected, match=r"velocity step of 0\.081 rad/s at 0\.000 s is 40\.5 rad/s"):
                check_motion(ramp, LOWER, UPPER, VELOCITY, limit)
        else:
            check_motion(ramp, LOWER, UPPER, VELOCITY, limit)
    # From a moving arm, the step is against its velocity: a cubic first segment starts at it, a linear one does not.
    moving = 0.5 * PAN
    cubic = JointTrajectoryData(UR_JOINT_NAMES, np.array([1.0]), (0.3 * PAN)[None], np.zeros((1, 6)))
    check_motion(executed_motion(cubic, 0.0, q0, moving), LOWER, UPPER, VELOCITY, limit, initial_velocity=moving)
    linear = JointTrajectoryData(UR_JOINT_NAMES, np.array([1.0]), (0.5 * PAN)[None])
    with pytest.raises(TrajectoryRejected, match=r"velocity step of 0\.5 rad/s"):  # 0.5 rad/s to 0 at the end
        check_motion(executed_motion(linear, 0.0, q0, moving), LOWER, UPPER, VELOCITY, limit, initial_velocity=moving)


def test_more_points_than_the_limit_are_refused():
    times = np.arange(1, MAX_TRAJECTORY_POINTS + 2) * 1e-3
    reject(JointTrajectoryData(UR_JOINT_NAMES, times, np.zeros((len(times), 6))), f"at most {MAX_TRAJECTORY_POINTS}")
