"""The prototype's kinematics kernels against friction.py's Pinocchio computation (independent: per-point
Pinocchio calls and world-frame formulas there, tray-frame formulas or a component-major forward pass here)."""

import numpy as np
import pytest

from research.planning import batched_kinematics, friction_rows
from tray_transport import friction
from tray_transport.friction import FrictionModel, SampledFrictionScale
from tray_transport.robot import TrayRobot


@pytest.fixture(scope="module")
def robot():
    return TrayRobot()


def _states(count, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(-3.0, 3.0, (count, 6)), rng.uniform(-2.5, 2.5, (count, 6)), rng.uniform(-10, 10, (count, 6))


CENTROIDS = np.array([[0.05, -0.03, 0.02], [0.0, 0.0, 0.025], [-0.08, 0.04, 0.05], [0.07, 0.07, 0.01]])
MU_S = np.array([0.2, 0.3, 0.12, 0.4])
MODELS = [FrictionModel.coulomb(),
          FrictionModel.learned("falling", SampledFrictionScale([0.0, 0.4, 1.0, 2.0], [1.0, 0.9, 0.7, 0.6]))]


@pytest.mark.parametrize("model", MODELS, ids=lambda m: m.name)
def test_friction_rows_match_friction_constraints(robot, model):
    q, qd, qdd = _states(40)
    kin = friction.inertial_kinematics(robot, q, qd, qdd, CENTROIDS)
    reference = friction.friction_constraints(kin, MU_S, model)
    cone, normal, d_cone, d_normal = friction_rows.rows(robot, q, qd, qdd, CENTROIDS, MU_S, model)
    np.testing.assert_allclose(cone, reference.cone, rtol=0, atol=1e-10)
    np.testing.assert_allclose(normal, reference.normal_acceleration, rtol=0, atol=1e-10)
    for index, (cone_ref, normal_ref) in enumerate(
        [(reference.cone_dq, reference.normal_dq), (reference.cone_dqd, reference.normal_dqd),
         (reference.cone_dqdd, reference.normal_dqdd)]
    ):
        np.testing.assert_allclose(d_cone[:, :, index], cone_ref, rtol=0, atol=1e-9 * np.abs(cone_ref).max())
        np.testing.assert_allclose(d_normal[:, :, index], normal_ref, rtol=0, atol=1e-9 * np.abs(normal_ref).max())
    values = friction_rows.values(robot, q, qd, qdd, CENTROIDS, MU_S, model)
    np.testing.assert_allclose(values[0], reference.cone, rtol=0, atol=1e-10)
    np.testing.assert_allclose(values[1], reference.normal_acceleration, rtol=0, atol=1e-10)


def test_friction_row_jacobian_matches_finite_differences(robot):
    """d(cone)/dq by central differences of the values: the Jacobian is the derivative, not just friction.py's."""
    q, qd, qdd = _states(5, seed=3)
    _, _, d_cone, _ = friction_rows.rows(robot, q, qd, qdd, CENTROIDS, MU_S, FrictionModel.coulomb())
    step = 1e-6
    for joint in range(6):
        shift = np.zeros(6)
        shift[joint] = step
        up = friction_rows.values(robot, q + shift, qd, qdd, CENTROIDS, MU_S, FrictionModel.coulomb())[0]
        down = friction_rows.values(robot, q - shift, qd, qdd, CENTROIDS, MU_S, FrictionModel.coulomb())[0]
        np.testing.assert_allclose(d_cone[:, :, 0, joint], (up - down) / (2 * step), rtol=1e-5, atol=1e-5)


def test_batched_values_match_per_point_pinocchio(robot):
    q, qd, qdd = _states(60, seed=1)  # below 150 points inertial_kinematics uses Pinocchio point by point
    reference = friction.inertial_kinematics(robot, q, qd, qdd, CENTROIDS, derivatives=False)
    kin = batched_kinematics.batched_values(robot, q, qd, qdd, CENTROIDS)
    np.testing.assert_allclose(kin.acceleration, reference.acceleration, rtol=0, atol=1e-11)
    np.testing.assert_allclose(kin.velocity, reference.velocity, rtol=0, atol=1e-12)
    np.testing.assert_allclose(kin.normal, reference.normal, rtol=0, atol=1e-13)
