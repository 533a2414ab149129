"""The friction rows in the tray's axes against physics.friction's world-frame computation (per-state
Pinocchio calls and world-frame formulas there, tray-frame formulas here) and against finite differences."""

import numpy as np
import pytest

from tray_transport.model.robot import TrayRobot
from tray_transport.physics.friction import FrictionModel, SampledFrictionScale, friction_constraints
from tray_transport.physics.inertial import inertial_kinematics
from tray_transport.physics.tray_axes import friction_rows, friction_values

CENTROIDS = np.array([[0.05, -0.03, 0.02], [0.0, 0.0, 0.025], [-0.08, 0.04, 0.05], [0.07, 0.07, 0.01]])
MU_S = np.array([0.2, 0.3, 0.12, 0.4])
MODELS = [
    FrictionModel.coulomb(),
    FrictionModel.learned("falling", SampledFrictionScale([0.0, 0.4, 1.0, 2.0], [1.0, 0.9, 0.7, 0.6])),
]


@pytest.fixture(scope="module")
def robot():
    return TrayRobot()


def states(count, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(-3.0, 3.0, (count, 6)), rng.uniform(-2.5, 2.5, (count, 6)), rng.uniform(-10, 10, (count, 6))


@pytest.mark.parametrize("model", MODELS, ids=lambda m: m.name)
def test_the_rows_are_friction_constraints(robot, model):
    q, qd, qdd = states(40)
    reference = friction_constraints(inertial_kinematics(robot, q, qd, qdd, CENTROIDS), MU_S, model)
    rows = friction_rows(robot, q, qd, qdd, CENTROIDS, MU_S, model)
    np.testing.assert_allclose(rows.cone, reference.cone, rtol=0, atol=1e-10)
    np.testing.assert_allclose(rows.normal, reference.normal_acceleration, rtol=0, atol=1e-10)
    pairs = [
        (reference.cone_dq, reference.normal_dq),
        (reference.cone_dqd, reference.normal_dqd),
        (reference.cone_dqdd, reference.normal_dqdd),
    ]
    for index, (cone_ref, normal_ref) in enumerate(pairs):
        atol_cone, atol_normal = 1e-9 * np.abs(cone_ref).max(), 1e-9 * np.abs(normal_ref).max()
        np.testing.assert_allclose(rows.cone_jacobian[:, :, index], cone_ref, rtol=0, atol=atol_cone)
        np.testing.assert_allclose(rows.normal_jacobian[:, :, index], normal_ref, rtol=0, atol=atol_normal)
    cone, normal = friction_values(robot, q, qd, qdd, CENTROIDS, MU_S, model)
    np.testing.assert_allclose(cone, reference.cone, rtol=0, atol=1e-10)
    np.testing.assert_allclose(normal, reference.normal_acceleration, rtol=0, atol=1e-10)


@pytest.mark.parametrize("model", MODELS, ids=lambda m: m.name)
def test_the_jacobian_is_the_derivative_of_the_values(robot, model):
    """Central differences of friction_values in q, qd and qdd: the Jacobian is the derivative."""
    q, qd, qdd = states(5, seed=3)
    rows = friction_rows(robot, q, qd, qdd, CENTROIDS, MU_S, model)
    step = 1e-6
    for kind in range(3):
        for joint in range(6):
            shift = np.zeros((3, 6))
            shift[kind, joint] = step
            up = friction_values(robot, q + shift[0], qd + shift[1], qdd + shift[2], CENTROIDS, MU_S, model)
            down = friction_values(robot, q - shift[0], qd - shift[1], qdd - shift[2], CENTROIDS, MU_S, model)
            np.testing.assert_allclose(
                rows.cone_jacobian[:, :, kind, joint], (up[0] - down[0]) / (2 * step), rtol=1e-5, atol=1e-5
            )
            np.testing.assert_allclose(
                rows.normal_jacobian[:, :, kind, joint], (up[1] - down[1]) / (2 * step), rtol=1e-5, atol=1e-5
            )
