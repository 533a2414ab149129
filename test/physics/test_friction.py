"""Inertial acceleration and friction constraints against closed forms and finite differences."""

import math

import numpy as np
import pinocchio as pin
import pytest

from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import TrayRobot, level_tray_pose
from tray_transport.physics.friction import STANDARD_GRAVITY as G
from tray_transport.physics.friction import FrictionModel, friction_constraints, friction_margin
from tray_transport.physics.inertial import inertial_kinematics
from tray_transport.physics.tilt import cone_tilt_slides, measure_static_friction

START = (0.75, 0.30, 0.20)
CENTRE = np.array([[0.0, 0.0, 0.03]])  # a cube's centroid 3 cm above the tray centre


@pytest.fixture(scope="module")
def robot():
    return TrayRobot()


@pytest.fixture(scope="module")
def q_level(robot):
    return robot.ik_tray_nearest(level_tray_pose(START), seed=[0.5, -2.7, -1.1, -0.9, -1.6, -2.1])


def tray_jacobian(robot, q):
    """6x6 Jacobian of the tray frame in base_link axes (linear rows first)."""
    return pin.computeFrameJacobian(robot.model, robot.data, q, robot.tray_frame, pin.LOCAL_WORLD_ALIGNED)


def joint_rates_for(robot, q, linear, angular=(0.0, 0.0, 0.0)):
    """Joint rates giving the tray frame the twist (linear, angular) in base_link axes."""
    return np.linalg.solve(tray_jacobian(robot, q), np.concatenate([linear, angular]))


def rotation_about_y(theta):
    pose = np.eye(4)
    pose[[0, 0, 2, 2], [0, 2, 0, 2]] = [math.cos(theta), math.sin(theta), -math.sin(theta), math.cos(theta)]
    return pose


def margin_of(robot, q, qd, qdd, centroids=CENTRE, mu_s=(0.21,), model=FrictionModel.coulomb()):
    margin, _ = friction_margin(robot, q[None], qd[None], qdd[None], centroids, list(mu_s), model)
    return margin[0]


def test_tray_at_rest_presses_with_gravity_along_the_normal(robot, q_level):
    kin = inertial_kinematics(robot, q_level, np.zeros(6), np.zeros(6), CENTRE)
    np.testing.assert_allclose(kin.acceleration[0, 0], [0, 0, G], atol=1e-12)
    np.testing.assert_allclose(kin.normal[0], [0, 0, 1], atol=1e-12)


@pytest.mark.parametrize("mu_s", [0.17, 0.21, 0.30])
def test_level_tray_accelerating_horizontally_has_zero_margin_at_mu_g(robot, q_level, mu_s):
    for direction in ([1.0, 0, 0], [0, 1.0, 0], [0.6, -0.8, 0]):
        direction = np.array(direction)
        at_limit = joint_rates_for(robot, q_level, mu_s * G * direction)
        zero = np.zeros(6)
        assert margin_of(robot, q_level, zero, at_limit, mu_s=[mu_s])[0] == pytest.approx(0.0, abs=1e-9)
        assert margin_of(robot, q_level, zero, 0.99 * at_limit, mu_s=[mu_s])[0] > 0
        assert margin_of(robot, q_level, zero, 1.01 * at_limit, mu_s=[mu_s])[0] < 0


@pytest.mark.parametrize("theta", [0.05, 0.15, 0.2070, 0.25, 0.4])
def test_static_tray_tilted_by_theta_changes_sign_at_tan_theta_mu(robot, q_level, theta):
    mu_s = 0.21
    q = robot.ik_tray_nearest(level_tray_pose(START) @ rotation_about_y(theta), seed=q_level)
    margin = margin_of(robot, q, np.zeros(6), np.zeros(6), mu_s=[mu_s])[0]
    assert margin == pytest.approx(mu_s * G * math.cos(theta) - G * math.sin(theta), abs=1e-9)
    assert (margin > 0) == (math.tan(theta) < mu_s)


def test_turning_about_base_z_slips_at_omega_squared_r_equal_mu_g(robot, q_level):
    mu_s = 0.21
    centroid = np.array([[0.05, -0.03, 0.02]])
    position = robot.tray_pose(q_level) @ np.append(centroid[0], 1.0)
    radius = math.hypot(position[0], position[1])
    omega_limit = math.sqrt(mu_s * G / radius)
    pan = np.eye(6)[0]
    for omega, sign in ((0.99 * omega_limit, 1), (omega_limit, 0), (1.01 * omega_limit, -1)):
        margin = margin_of(robot, q_level, omega * pan, np.zeros(6), centroid, [mu_s])[0]
        if sign == 0:
            assert margin == pytest.approx(0.0, abs=1e-9)
        else:
            assert np.sign(margin) == sign
    # Off-centre objects feel more: the one further from the axis has the smaller margin.
    inner, outer = np.array([[0.0, 0.0, 0.02]]), centroid
    omega = 0.9 * omega_limit
    assert (
        margin_of(robot, q_level, omega * pan, np.zeros(6), outer)[0]
        < margin_of(robot, q_level, omega * pan, np.zeros(6), inner)[0]
    )


def test_euler_term_appears_under_angular_acceleration(robot, q_level):
    centroid = np.array([[0.05, -0.03, 0.02]])
    position = robot.tray_pose(q_level) @ np.append(centroid[0], 1.0)
    radius = math.hypot(position[0], position[1])
    omega, beta = 1.2, 3.0
    pan = np.eye(6)[0]
    kin = inertial_kinematics(robot, q_level, omega * pan, beta * pan, centroid)
    horizontal = kin.acceleration[0, 0, :2]
    radial = -position[:2] / radius  # base_link and base share the z axis; r is frame-free
    tangential = np.array([-radial[1], radial[0]])
    # In base_link coordinates the point is at -x, -y of its base coordinates.
    radial_bl, tangential_bl = -radial, -tangential
    assert horizontal @ radial_bl == pytest.approx(omega**2 * radius, rel=1e-9)
    assert abs(horizontal @ tangential_bl) == pytest.approx(beta * radius, rel=1e-9)
    assert kin.acceleration[0, 0, 2] == pytest.approx(G, abs=1e-9)


def test_tray_tilted_into_the_acceleration_has_no_tangential_part(robot, q_level):
    accel = 4.0
    tilt = math.atan2(accel, G)
    # Lean the normal towards +x of base_link: the inertial acceleration (a, 0, g) lies along it.
    pose_base_link = np.diag([-1.0, -1.0, 1.0, 1.0]) @ level_tray_pose(START)
    pose_base_link = pose_base_link.copy()
    pose_base_link[:3, :3] = rotation_about_y(tilt)[:3, :3] @ pose_base_link[:3, :3]
    q = robot.ik_tray_nearest(pose_base_link, "base_link", seed=q_level)
    qdd = joint_rates_for(robot, q, [accel, 0.0, 0.0])
    kin = inertial_kinematics(robot, q, np.zeros(6), qdd, np.zeros((1, 3)))
    a, n = kin.acceleration[0, 0], kin.normal[0]
    np.testing.assert_allclose(a - (a @ n) * n, 0.0, atol=1e-9)
    mu_s = 0.21
    margin = margin_of(robot, q, np.zeros(6), qdd, np.zeros((1, 3)), [mu_s])[0]
    assert margin == pytest.approx(mu_s * math.hypot(accel, G), rel=1e-9)


def test_learned_alpha_scales_the_cone(robot, q_level):
    c = 0.4
    model = FrictionModel.learned("quadratic", lambda v: (1.0 - c * v**2, -2.0 * c * v))
    mu_s, speed = 0.21, 0.8
    qd = joint_rates_for(robot, q_level, [speed, 0.0, 0.0])
    # Cancel the velocity-product part of the classical acceleration, then add a horizontal a.
    drift = inertial_kinematics(robot, q_level, qd, np.zeros(6), np.zeros((1, 3))).acceleration[0, 0]
    drift_rates = joint_rates_for(robot, q_level, -(drift - [0, 0, G]))
    limit = (1.0 - c * speed**2) * mu_s * G
    kin = inertial_kinematics(robot, q_level, qd, drift_rates, np.zeros((1, 3)))
    assert np.linalg.norm(kin.velocity[0, 0]) == pytest.approx(speed, rel=1e-9)
    np.testing.assert_allclose(kin.acceleration[0, 0], [0, 0, G], atol=1e-9)
    qdd = drift_rates + joint_rates_for(robot, q_level, [0.0, limit, 0.0])
    assert margin_of(robot, q_level, qd, qdd, np.zeros((1, 3)), [mu_s], model)[0] == pytest.approx(0.0, abs=1e-9)
    assert margin_of(robot, q_level, qd, qdd, np.zeros((1, 3)), [mu_s])[0] > 0.0  # Coulomb still holds


def random_states(rng, n):
    return rng.uniform(-2.5, 2.5, (n, 6)), rng.uniform(-2, 2, (n, 6)), rng.uniform(-8, 8, (n, 6))


@pytest.mark.parametrize(
    "model",
    [FrictionModel.coulomb(), FrictionModel.learned("quadratic", lambda v: (1.0 - 0.3 * v**2, -0.6 * v))],
    ids=["coulomb", "learned"],
)
def test_every_derivative_agrees_with_central_differences(robot, model):
    rng = np.random.default_rng(5)
    q, qd, qdd = random_states(rng, 8)
    centroids = np.array([[0.0, 0.0, 0.03], [0.06, -0.04, 0.02], [-0.05, 0.07, 0.05]])
    mu_s = np.array([0.17, 0.21, 0.30])
    kin = inertial_kinematics(robot, q, qd, qdd, centroids)
    cons = friction_constraints(kin, mu_s, model)
    step = 1e-6
    for which, name in enumerate(("dq", "dqd", "dqdd")):
        for joint in range(6):
            plus = [q.copy(), qd.copy(), qdd.copy()]
            minus = [q.copy(), qd.copy(), qdd.copy()]
            plus[which][:, joint] += step
            minus[which][:, joint] -= step
            kp, km = (inertial_kinematics(robot, *x, centroids) for x in (plus, minus))
            cp, cm = friction_constraints(kp, mu_s, model), friction_constraints(km, mu_s, model)
            checks = [
                ((kp.acceleration - km.acceleration) / (2 * step), getattr(kin, "da_" + name)[..., joint]),
                ((cp.cone - cm.cone) / (2 * step), getattr(cons, "cone_" + name)[..., joint]),
                (
                    (cp.normal_acceleration - cm.normal_acceleration) / (2 * step),
                    getattr(cons, "normal_" + name)[..., joint],
                ),
            ]
            if name != "dqdd":
                checks.append(((kp.velocity - km.velocity) / (2 * step), getattr(kin, "dv_" + name)[..., joint]))
            if name == "dq":
                checks.append(((kp.normal - km.normal) / (2 * step), kin.dn_dq[..., joint]))
            for numeric, analytic in checks:
                scale = max(1.0, np.abs(analytic).max())
                assert np.abs(numeric - analytic).max() <= 1e-6 * scale


def test_cone_function_is_smooth_at_rest_and_exact_on_the_cone(robot, q_level):
    # At rest the tangential part vanishes; the gradient still matches finite differences.
    kin = inertial_kinematics(robot, q_level[None], np.zeros((1, 6)), np.zeros((1, 6)), CENTRE)
    cons = friction_constraints(kin, [0.21])
    step = 1e-6
    for joint in range(6):
        bump = np.zeros((1, 6))
        bump[0, joint] = step
        cp = friction_constraints(inertial_kinematics(robot, q_level[None], np.zeros((1, 6)), bump, CENTRE), [0.21])
        cm = friction_constraints(inertial_kinematics(robot, q_level[None], np.zeros((1, 6)), -bump, CENTRE), [0.21])
        assert (cp.cone - cm.cone)[0, 0] / (2 * step) == pytest.approx(cons.cone_dqdd[0, 0, joint], abs=1e-6)
    # Sign agreement with the exact margin on random states (no pyramid, no outer cone).
    rng = np.random.default_rng(9)
    q, qd, qdd = random_states(rng, 400)
    kin = inertial_kinematics(robot, q, qd, 0.3 * qdd, CENTRE, derivatives=False)
    s = np.einsum("nmk,nk->nm", kin.acceleration, kin.normal)
    kin_d = inertial_kinematics(robot, q, qd, 0.3 * qdd, CENTRE)
    cons = friction_constraints(kin_d, [0.21])
    pressed = s > 0.1
    assert pressed.sum() > 50
    assert np.all((cons.cone[pressed] >= 0) == (cons.margin[pressed] >= 0))


def test_inertial_acceleration_matches_second_difference_of_the_centroid_position(robot, q_level):
    rng = np.random.default_rng(4)
    amplitude, rate, phase = rng.uniform(0.2, 0.6, 6), rng.uniform(0.5, 2.0, 6), rng.uniform(0, 6, 6)
    centroid = np.array([0.04, -0.06, 0.03])

    def joints(t):
        return (
            q_level + amplitude * np.sin(rate * t + phase),
            amplitude * rate * np.cos(rate * t + phase),
            -amplitude * rate**2 * np.sin(rate * t + phase),
        )

    def position(t):
        pose = robot.tray_pose(joints(t)[0], "base_link")
        return pose[:3, :3] @ centroid + pose[:3, 3]

    h = 1e-4
    for t in rng.uniform(0, 5, 10):
        q, qd, qdd = joints(t)
        kin = inertial_kinematics(robot, q, qd, qdd, centroid[None], derivatives=False)
        second_difference = (position(t + h) - 2 * position(t) + position(t - h)) / h**2
        velocity = (position(t + h) - position(t - h)) / (2 * h)
        np.testing.assert_allclose(kin.acceleration[0, 0], second_difference + [0, 0, G], atol=1e-5)
        np.testing.assert_allclose(kin.velocity[0, 0], velocity, atol=1e-6)


@pytest.mark.parametrize("mu_s", [0.17, 0.18, 0.21, 0.25, 0.30])
def test_tilt_measurement_returns_tan_of_the_first_sliding_step(robot, q_level, mu_s):
    measured = measure_static_friction(
        cone_tilt_slides(robot, q_level, TransportedObject("cube", (0.0, 0.0, 0.03), mu_s))
    )
    theta_min = 0.01 * math.ceil(math.atan(mu_s) / 0.01)
    assert measured == pytest.approx(math.tan(theta_min), rel=1e-12)
    assert 0.0 < measured - mu_s <= math.tan(math.atan(mu_s) + 0.01) - mu_s
