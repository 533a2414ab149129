"""Tray-object physics against closed forms, the planner's model and the tilt measurement."""

import math

import numpy as np
import pytest

from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import TrayRobot
from tray_transport.physics.friction import STANDARD_GRAVITY as G
from tray_transport.physics.inertial import inertial_kinematics
from tray_transport.physics.tilt import measure_static_friction
from tray_transport.physics.tray_motion import TrayMotionSample, robot_tray_motion
from tray_transport.sim.tray_physics import TrayPhysics, VibrationModel, physics_tilt_slides, simulate

RADIUS = 0.15
RATE = 2000.0


def translating(acceleration, duration, velocity0=(0.0, 0.0, 0.0)):
    """A level tray under constant horizontal acceleration: samples and times."""
    times = np.arange(0.0, duration + 0.5 / RATE, 1.0 / RATE)
    a = np.asarray(acceleration, dtype=float)
    samples = [TrayMotionSample(np.eye(3), np.asarray(velocity0) + a * t, a, np.zeros(3), np.zeros(3)) for t in times]
    return samples, times


def test_step_above_the_limit_slides_by_the_kinetic_friction_formula():
    mu_s, ratio, a, duration = 0.21, 0.8, 3.0, 0.3
    physics = TrayPhysics([TransportedObject("cube", (0.0, 0.0, 0.02), mu_s)], RADIUS, kinetic_ratio=ratio, rate=RATE)
    truth = simulate(physics, *translating((a, 0.0, 0.0), duration))[0]
    expected = -0.5 * (a - ratio * mu_s * G) * duration**2  # relative to the tray, against a
    assert truth.displacement[-1, 0] == pytest.approx(expected, rel=2e-3)
    assert abs(truth.displacement[-1, 1]) < 1e-12
    assert truth.slip_onsets == [pytest.approx(1.0 / RATE)]


def test_below_the_limit_nothing_moves():
    mu_s = 0.21
    physics = TrayPhysics([TransportedObject("cube", (0.02, -0.01, 0.02), mu_s)], RADIUS, rate=RATE)
    truth = simulate(physics, *translating((0.99 * mu_s * G, 0.0, 0.0), 0.5))[0]
    assert np.abs(truth.displacement).max() < 1e-6
    assert truth.slip_onsets == [] and not truth.fell_off


def test_sliding_object_stops_and_sticks_when_the_tray_stops_accelerating():
    mu_s, ratio, a = 0.3, 0.8, 4.0
    samples, times = translating((a, 0.0, 0.0), 0.2)
    coast = [TrayMotionSample(np.eye(3), samples[-1].velocity, np.zeros(3), np.zeros(3), np.zeros(3))] * 400
    coast_times = times[-1] + np.arange(1, 401) / RATE
    physics = TrayPhysics([TransportedObject("cube", (0.0, 0.0, 0.02), mu_s)], RADIUS, kinetic_ratio=ratio, rate=RATE)
    truth = simulate(physics, samples + coast, np.concatenate([times, coast_times]))[0]
    relative_speed = (a - ratio * mu_s * G) * 0.2
    stop_after = relative_speed / (ratio * mu_s * G)  # kinetic friction alone decelerates it
    ((start, end),) = truth.sliding_intervals
    assert end - times[-1] == pytest.approx(stop_after, abs=2.0 / RATE)
    assert np.ptp(truth.positions[-100:, 0]) == 0.0


def test_turning_tray_throws_off_centre_objects_first_and_outward():
    mu_s, radius0, ramp = 0.25, 0.5, 2.0  # tray origin 0.5 m from the axis; omega = ramp * t
    times = np.arange(0.0, 1.5, 1.0 / RATE)
    samples = []
    for t in times:
        angle, omega = 0.5 * ramp * t**2, ramp * t
        rotation = np.array([[math.cos(angle), -math.sin(angle), 0], [math.sin(angle), math.cos(angle), 0], [0, 0, 1]])
        radial = rotation[:, 0]
        tangent = rotation[:, 1]
        velocity = omega * radius0 * tangent
        acceleration = -(omega**2) * radius0 * radial + ramp * radius0 * tangent
        samples.append(
            TrayMotionSample(rotation, velocity, acceleration, np.array([0, 0, omega]), np.array([0, 0, ramp]))
        )
    objects = [TransportedObject("outer", (0.1, 0.0, 0.02), mu_s), TransportedObject("inner", (-0.1, 0.0, 0.02), mu_s)]
    outer, inner = simulate(TrayPhysics(objects, RADIUS, rate=RATE), samples, times)
    assert outer.slip_onsets and inner.slip_onsets
    assert outer.slip_onsets[0] < inner.slip_onsets[0]
    # Onset where the centripetal and Euler demand reach mu_s g at the outer radius.
    r = radius0 + 0.1
    onset = outer.slip_onsets[0]
    assert math.hypot((ramp * onset) ** 2 * r, ramp * r) == pytest.approx(mu_s * G, rel=5e-3)
    moved = outer.positions[min(len(times) - 1, int(onset * RATE) + 200)] - outer.positions[0]
    assert moved[0] > 0.0  # outward along the tray's radial axis


def test_object_leaving_the_disc_falls_off():
    physics = TrayPhysics([TransportedObject("coin", (0.12, 0.0, 0.001), 0.2)], RADIUS, rate=RATE)
    truth = simulate(physics, *translating((-8.0, 0.0, 0.0), 0.5))[0]
    assert truth.fell_off and truth.fell_off_time is not None
    assert np.linalg.norm(truth.positions[-1]) > RADIUS


def test_physics_demand_is_the_planners_inertial_acceleration_on_the_robot():
    robot = TrayRobot()
    rng = np.random.default_rng(3)
    centroid = (0.05, -0.04, 0.03)
    physics = TrayPhysics([TransportedObject("cube", centroid, 0.3)], RADIUS)
    for _ in range(10):
        q, qd, qdd = rng.uniform(-2, 2, 6), rng.uniform(-1, 1, 6), rng.uniform(-4, 4, 6)
        motion = robot_tray_motion(robot, q, qd, qdd)
        tangential, normal = physics.demand(motion, 0.0)
        planner = inertial_kinematics(robot, q, qd, qdd, np.array([centroid]), derivatives=False).acceleration[0, 0]
        np.testing.assert_allclose(motion.rotation.T @ planner, np.r_[tangential[0], normal[0]], atol=1e-12)


@pytest.mark.parametrize("mu_s", [0.17, 0.21, 0.30, 0.45])
def test_tilt_measurement_on_the_simulated_tray(mu_s):
    measured = measure_static_friction(physics_tilt_slides(TransportedObject("cube", (0.0, 0.0, 0.02), mu_s), RADIUS))
    assert abs(measured - mu_s) <= 0.01


@pytest.mark.parametrize("speed", [0.3, 0.6, 1.0])
def test_alpha_true_is_recovered_from_slow_ramps_at_constant_speed(speed):
    """Ramp the horizontal acceleration slowly at a constant tray speed: slip at alpha_true mu_s g."""
    mu_s = 0.25
    vibration = VibrationModel()
    ramp = 0.1 * mu_s * G  # m/s^3: 10 % of the static limit per second, 0.2 % per vibration period
    times = np.arange(0.0, 12.0, 1.0 / RATE)
    samples = (
        TrayMotionSample(
            np.eye(3), np.array([speed, 0.0, 0.0]), np.array([ramp * t, 0.0, 0.0]), np.zeros(3), np.zeros(3)
        )
        for t in times
    )
    physics = TrayPhysics([TransportedObject("cube", (0.0, 0.0, 0.02), mu_s)], RADIUS, vibration=vibration, rate=RATE)
    for motion, t in zip(samples, times):
        physics.step(motion, float(t))
        if physics.sliding[0]:
            break
    onset = physics.truth()[0].slip_onsets[0]
    measured_alpha = ramp * onset / (mu_s * G)
    assert measured_alpha == pytest.approx(float(vibration.alpha_true(speed, mu_s)), abs=0.01)
    assert 0.6 <= float(vibration.alpha_true(1.0, mu_s)) <= 0.7
