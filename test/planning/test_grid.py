"""The trajectory's affine maps against the piecewise cubic integrated step by step."""

import numpy as np
import pytest

from tray_transport.planning.grid import Grid, UnitStep, per_joint

HORIZON = 8


def integrated(u: np.ndarray, t_step: float, s: float):
    """(q, qd, qdd) at s steps of the constant-jerk motion from rest with waypoint accelerations u (K, n)."""
    accelerations = np.vstack([np.zeros(u.shape[1]), u, np.zeros(u.shape[1])])
    q, qd = np.zeros(u.shape[1]), np.zeros(u.shape[1])
    for i in range(HORIZON):
        a0, jerk = accelerations[i], (accelerations[i + 1] - accelerations[i]) / t_step
        tau = min(max(s - i, 0.0), 1.0) * t_step
        if s < i + 1 or i == HORIZON - 1:
            return (
                q + qd * tau + a0 * tau**2 / 2 + jerk * tau**3 / 6,
                qd + a0 * tau + jerk * tau**2 / 2,
                a0 + jerk * tau,
            )
        q, qd = q + qd * t_step + a0 * t_step**2 / 2 + jerk * t_step**3 / 6, qd + a0 * t_step + jerk * t_step**2 / 2


@pytest.mark.parametrize("t_step", [0.01, 0.25])
def test_the_maps_are_the_constant_jerk_motion(t_step):
    rng = np.random.default_rng(1)
    u = rng.normal(size=(HORIZON - 1, 2))
    grid = Grid(HORIZON, t_step)
    points = np.array([0.0, 0.3, 1.0, 2.5, 7.99, 8.0])
    eq, ev, ea = grid.at(points)
    for k, s in enumerate(points):
        q, qd, qdd = integrated(u, t_step, s)
        np.testing.assert_allclose(eq[k] @ u, q, atol=1e-12)
        np.testing.assert_allclose(ev[k] @ u, qd, atol=1e-12)
        np.testing.assert_allclose(ea[k] @ u, qdd, atol=1e-12)
    # The waypoint maps are the maps at whole steps.
    q_way, qd_way, qdd_way = grid.states(np.zeros(2), u)
    at_waypoints = grid.at(np.arange(HORIZON + 1.0))
    np.testing.assert_allclose(q_way, at_waypoints[0] @ u, atol=1e-12)
    np.testing.assert_allclose(qd_way, at_waypoints[1] @ u, atol=1e-12)
    np.testing.assert_allclose(qdd_way, at_waypoints[2] @ u, atol=1e-12)
    np.testing.assert_allclose(grid.jerk @ u, np.diff(qdd_way, axis=0) / t_step, atol=1e-9)


def test_per_joint_is_the_kronecker_product():
    matrix = np.arange(6.0).reshape(2, 3)
    np.testing.assert_array_equal(per_joint(matrix, 4), np.kron(matrix, np.eye(4)))


def test_the_null_basis_spans_the_goal_rows_null_space():
    n = 6
    unit = UnitStep.build(HORIZON, n, 10.0, 100.0)
    k = HORIZON - 1
    assert unit.null_basis.shape == (k * n, k * n - 2 * n)
    np.testing.assert_allclose(unit.goal_rows @ unit.null_basis, 0.0, atol=1e-12)
    np.testing.assert_allclose(unit.null_basis.T @ unit.null_basis, np.eye(k * n - 2 * n), atol=1e-12)
    np.testing.assert_allclose(unit.goal_q @ unit.goal_r, unit.goal_rows.T, atol=1e-12)
    assert UnitStep.cached(HORIZON, n, 10.0, 100.0) is UnitStep.cached(HORIZON, n, 10.0, 100.0)
