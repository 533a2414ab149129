"""The JTC's interpolation (closed forms at the knots, continuity) and its acceptance checks."""

import numpy as np
import pytest

from tray_transport.description import UR_JOINT_NAMES
from tray_transport.trajectory import Interpolant, JointTrajectoryData, TrajectoryRejected, minimum_jerk, sample, validate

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
    times = np.concatenate([[-0.5, 0.0], trajectory.times, rng.uniform(0.0, trajectory.duration, 40), [trajectory.duration + 1.0]])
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
        tuple(UR_JOINT_NAMES[i] for i in order), good.times, good.positions[:, order], good.velocities[:, order], good.accelerations[:, order]
    )
    validate(shuffled, UR_JOINT_NAMES, LOWER, UPPER, VELOCITY)
    np.testing.assert_allclose(shuffled.reordered(UR_JOINT_NAMES).positions, good.positions)
