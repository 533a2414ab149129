"""The working-set QP against the full QP (every row) solved directly, and its warm-start state."""

import numpy as np
import proxsuite
import pytest

from planning.test_planner import CUBE, GOAL, START
from tray_transport.model.robot import TrayRobot, level_tray_pose
from tray_transport.physics.friction import FrictionModel
from tray_transport.planning import PlannerSettings, TransportPlanner, TransportProblem
from tray_transport.planning.constraints import StepConstraints
from tray_transport.planning.deadline import Deadline
from tray_transport.planning.fixed_step_sqp import FixedStepSQP
from tray_transport.planning.verification import Verification
from tray_transport.planning.working_set_qp import TIMED_OUT, WorkingSetQP


@pytest.fixture(scope="module")
def linearised():
    """The paper's task linearised at its optimum rescaled to a 4 % shorter t_step (friction rows bind)."""
    robot, settings = TrayRobot(), PlannerSettings()
    q_start = robot.ik_tray_nearest(level_tray_pose(START), seed=[0.55, -2.75, -1.07, -0.88, -1.57, -2.1])
    q_goal = robot.ik_tray_nearest(level_tray_pose(GOAL), seed=q_start)
    problem = TransportProblem(q_start, q_goal, [CUBE], FrictionModel.coulomb())
    plan = TransportPlanner(robot, settings).plan(problem)
    assert plan.success, plan.message
    t_step = 0.96 * plan.t_step
    u = plan.accelerations[1:-1] * (plan.t_step / t_step) ** 2
    constraints = StepConstraints(robot, settings, problem, q_start, q_goal, t_step)
    sqp = FixedStepSQP(constraints, WorkingSetQP(settings), Verification(robot, settings, problem, q_start), [])
    rows = constraints.rows(u)
    objective = sqp.objective(u, settings.proximal_weight)
    start = np.append(u.ravel() / constraints.scale, constraints.violation(constraints.values(u)))
    return settings, constraints, rows, objective, start


def full_qp(objective, rows, eps):
    """The same QP with every row, solved cold by ProxSuite, in (w, sigma)."""
    basis, w_goal = objective.basis, objective.w_goal
    n_u, n_y = basis.shape
    reduce = np.zeros((n_u + 1, n_y + 1))
    reduce[:n_u, :n_y], reduce[n_u, n_y] = basis, 1.0
    offset = rows.matrix[:, :n_u] @ w_goal
    qp = proxsuite.proxqp.dense.QP(n_y + 1, 0, len(rows.low), False)
    qp.settings.eps_abs = eps
    qp.settings.max_iter = 100000
    qp.init(
        objective.hessian, objective.gradient, None, None, rows.matrix @ reduce, rows.low - offset, rows.high - offset
    )
    qp.solve()
    assert qp.results.info.status == proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
    return np.append(w_goal + basis @ qp.results.x[:n_y], qp.results.x[n_y])


def test_the_working_set_solution_is_the_full_qps(linearised):
    settings, constraints, rows, objective, start = linearised
    qp = WorkingSetQP(settings)
    solution = qp.solve(objective, rows, start, Deadline())
    assert solution.solved and solution.status == proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
    x = np.append(solution.w, solution.sigma)
    working = qp.iterate[1] != 0.0
    assert working.sum() < 0.5 * len(rows.low)  # it did solve a smaller QP
    reference = full_qp(objective, rows, 1e-9)
    # Both meet every row to the QP's tolerance, and they are the same point (the QP is strictly convex).
    for point in (x, reference):
        activity = rows.matrix @ point
        assert np.all(activity >= rows.low - 10 * settings.qp_eps_abs)
        assert np.all(activity <= rows.high + 10 * settings.qp_eps_abs)
    np.testing.assert_allclose(x, reference, atol=1e-3)
    # The goal and rest rows hold to rounding: w lies on w_goal + span(Z).
    w = x[: constraints.n_u]
    np.testing.assert_allclose(constraints.equality[:, : constraints.n_u] @ w, constraints.equality_rhs, atol=1e-9)


def test_stationarity_with_the_multipliers_of_every_row(linearised):
    """KKT: H x + g + C' z = 0 in (y, sigma), with z the kept multipliers of every row (0 off the working set)."""
    settings, constraints, rows, objective, start = linearised
    qp = WorkingSetQP(settings)
    solution = qp.solve(objective, rows, start, Deadline())
    x_kept, z_full = qp.iterate
    basis, w_goal = objective.basis, objective.w_goal
    n_u, n_y = basis.shape
    y = np.append(basis.T @ (x_kept[:n_u] - w_goal), x_kept[n_u])
    reduced_rows = np.hstack([rows.matrix[:, :n_u] @ basis, rows.matrix[:, n_u:]])
    residual = objective.hessian @ y + objective.gradient + reduced_rows.T @ z_full
    assert np.abs(residual).max() < 1e-3 * max(1.0, np.abs(objective.gradient).max())
    activity = rows.matrix @ np.append(solution.w, solution.sigma)
    # Complementarity: a row with a multiplier is at one of its bounds.
    slack = np.minimum(activity - rows.low, rows.high - activity)
    assert np.all(slack[np.abs(z_full) > 1e-6] < 1e-3)


def test_the_warm_start_state_lives_across_t_steps_and_ends_with_the_plan(linearised):
    settings, _, rows, objective, start = linearised
    qp = WorkingSetQP(settings)
    first = qp.solve(objective, rows, start, Deadline())
    carried = qp.carried
    assert carried is not None and len(carried) == len(rows.low)
    qp.forget_iterate()  # a new t_step: its first QP starts from the carried multipliers
    assert qp.iterate is None and qp.carried is carried
    again = qp.solve(objective, rows, start, Deadline())
    np.testing.assert_allclose(again.w, first.w, atol=1e-3)  # both to the QP tolerance
    late = Deadline(0.0)
    while not late.passed():
        pass
    timed_out = qp.solve(objective, rows, start, late)
    assert timed_out.status == TIMED_OUT and not timed_out.solved and timed_out.solves == 0
    assert qp.iterate is None  # nothing half-solved is kept
    qp.reset()
    assert qp.carried is None and qp.iterate is None
