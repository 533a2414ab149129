"""Benchmark: one SQP subproblem as the condensed dense QP (the planner's) and in full state form.

The subproblem is the planner's QP at the time-optimal t_step of the paper's task (Coulomb,
cube, mu_s 0.21), linearised at the optimum, with every row (no working set):
- condensed: variables the free accelerations qdd_1..qdd_{H-1} (+ the shared slack), dense,
  every state an affine map of them (proxsuite.proxqp.dense);
- full state: variables x_i = [q_i, qd_i, qdd_i] for i = 0..H (+ slack), the integration
  as equality rows, every row touching only the states of its step (proxsuite.proxqp.sparse,
  and the same matrices through the dense solver).
All three are solved cold to the planner's tolerance and must reach the same optimum.

Run:  .venv/bin/python bench/bench_qp_formulations.py
Writes bench/results/qp_formulations.json.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

for variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(variable, "1")

import numpy as np  # noqa: E402
import proxsuite  # noqa: E402
import scipy.sparse as sp  # noqa: E402

from tray_transport.model.objects import TransportedObject  # noqa: E402
from tray_transport.model.robot import TrayRobot, level_tray_pose  # noqa: E402
from tray_transport.physics.friction import FrictionModel, friction_constraints  # noqa: E402
from tray_transport.physics.inertial import inertial_kinematics  # noqa: E402
from tray_transport.planning import TransportPlanner, TransportProblem  # noqa: E402
from tray_transport.planning.constraints import StepConstraints  # noqa: E402
from tray_transport.planning.fixed_step_sqp import FixedStepSQP  # noqa: E402
from tray_transport.planning.verification import Verification  # noqa: E402
from tray_transport.planning.working_set_qp import WorkingSetQP  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results" / "qp_formulations.json"


class SQPView:
    """The planner's SQP at one t_step (its constraints, limits and objective) under one set of names."""

    def __init__(self, planner: TransportPlanner, problem: TransportProblem, q_start, q_goal, t_step: float):
        settings = planner.settings
        self.planner, self.robot, self.q_goal = planner, planner.robot, q_goal
        self.constraints = StepConstraints(planner.robot, settings, problem, q_start, q_goal, t_step)
        verify = Verification(planner.robot, settings, problem, q_start)
        self.sqp = FixedStepSQP(self.constraints, WorkingSetQP(settings), verify, [])

    def __getattr__(self, name):
        for part in (self.constraints, self.constraints.limits, self.sqp):
            if hasattr(part, name):
                return getattr(part, name)
        raise AttributeError(name)

    def _rows(self, u):
        rows = self.constraints.rows(u)
        return rows.matrix, rows.low, rows.high, rows.unit

    def _states(self, u):
        return self.constraints.states(u)


def condensed_cost(sqp: SQPView, u: np.ndarray):
    n_u = sqp.n_u
    hessian = np.zeros((n_u + 1, n_u + 1))
    hessian[:n_u, :n_u] = sqp.hessian_jerk + sqp.settings.proximal_weight * sqp.proximal_metric
    hessian[n_u, n_u] = 1e-6
    gradient = np.zeros(n_u + 1)
    gradient[:n_u] = -sqp.settings.proximal_weight * (sqp.proximal_metric @ (u.ravel() / sqp.scale))
    gradient[n_u] = sqp.settings.penalty
    return hessian, gradient


def condensed_qp(sqp: SQPView, u: np.ndarray):
    rows, low, high, unit = sqp._rows(u)
    hessian, gradient = condensed_cost(sqp, u)
    n_u = sqp.n_u
    sigma = np.zeros((1, n_u + 1))
    sigma[0, n_u] = 1.0
    rows, low, high = np.vstack([rows, sigma]), np.append(low, 0.0), np.append(high, 1e6)
    w = np.append(u.ravel() / sqp.scale, 0.0)
    activity = rows @ w
    working = np.minimum(activity - low, high - activity) <= sqp.settings.working_band * np.append(unit, 0.0)
    return hessian, gradient, sqp.equality, sqp.equality_rhs, rows, low, high, None, working


def full_state_qp(sqp: SQPView, u: np.ndarray):
    """The same QP over all states: z = [x_0..x_H (each [q, qd, qdd] of 6 joints), sigma].

    Integration and boundary states are equality rows; every inequality row reads only the
    states at the two ends of its step (the state inside a step is an affine map of them).
    Returns the QP and the matrix taking z to the condensed variables (w, sigma).
    """
    settings = sqp.settings
    n, horizon, t = sqp.n, sqp.horizon, sqp.t
    n_state = 3 * n * (horizon + 1)
    n_z = n_state + 1
    q_way, v_way, a_way = sqp.planner.states(sqp.q_start, u, t)

    def index(i, kind):  # first column of (waypoint i, kind 0 q / 1 qd / 2 qdd)
        return (i * 3 + kind) * n

    equality, rhs = [], []
    eye = np.eye(n)
    for i in range(horizon):
        row = np.zeros((n, n_z))
        row[:, index(i + 1, 0) : index(i + 1, 0) + n] = eye
        row[:, index(i, 0) : index(i, 0) + n] = -eye
        row[:, index(i, 1) : index(i, 1) + n] = -t * eye
        row[:, index(i, 2) : index(i, 2) + n] = -t * t / 3 * eye
        row[:, index(i + 1, 2) : index(i + 1, 2) + n] = -t * t / 6 * eye
        equality.append(row)
        rhs.append(np.zeros(n))
        row = np.zeros((n, n_z))
        row[:, index(i + 1, 1) : index(i + 1, 1) + n] = eye
        row[:, index(i, 1) : index(i, 1) + n] = -eye
        row[:, index(i, 2) : index(i, 2) + n] = -t / 2 * eye
        row[:, index(i + 1, 2) : index(i + 1, 2) + n] = -t / 2 * eye
        equality.append(row)
        rhs.append(np.zeros(n))
    for i, q_end in ((0, sqp.q_start), (horizon, sqp.q_goal)):
        for kind, values in ((0, q_end), (1, np.zeros(n)), (2, np.zeros(n))):
            row = np.zeros((n, n_z))
            row[:, index(i, kind) : index(i, kind) + n] = eye
            equality.append(row)
            rhs.append(values)

    def local_map(point):
        """(n, n_z) matrices giving q, qd, qdd at `point` (in steps) from the two end states."""
        i = min(int(np.floor(point)), horizon - 1)
        tau = (point - i) * t
        maps = [np.zeros((n, n_z)) for _ in range(3)]
        q0, v0, a0, a1 = index(i, 0), index(i, 1), index(i, 2), index(i + 1, 2)
        for m, coefficients in zip(
            maps,
            (
                {q0: 1.0, v0: tau, a0: tau**2 / 2 - tau**3 / (6 * t), a1: tau**3 / (6 * t)},
                {v0: 1.0, a0: tau - tau**2 / (2 * t), a1: tau**2 / (2 * t)},
                {a0: 1.0 - tau / t, a1: tau / t},
            ),
        ):
            for column, value in coefficients.items():
                m[:, column : column + n] = value * eye
        return maps

    maps = [local_map(point) for point in sqp.points]
    rows, lows, highs, units = [], [], [], []
    for i in range(horizon):  # jerk
        row = np.zeros((n, n_z))
        row[:, index(i + 1, 2) : index(i + 1, 2) + n] = eye / t
        row[:, index(i, 2) : index(i, 2) + n] = -eye / t
        rows.append(row)
        lows.append(-sqp.j_max)
        highs.append(sqp.j_max)
        units.append(sqp.j_max)
    for q_map, v_map, _ in maps:  # velocity and position at the points
        rows += [v_map, q_map]
        lows += [-sqp.v_max, sqp.lower]
        highs += [sqp.v_max, sqp.upper]
        units += [sqp.v_max, np.ones(n)]
    for i in range(1, horizon):  # acceleration limits
        row = np.zeros((n, n_z))
        row[:, index(i, 2) : index(i, 2) + n] = eye
        rows.append(row)
        lows.append(-sqp.a_max)
        highs.append(sqp.a_max)
        units.append(sqp.a_max)
    kin = inertial_kinematics(sqp.robot, *sqp._states(u), sqp.centroids)
    cons = friction_constraints(kin, sqp.mu_s, FrictionModel.coulomb())
    state_now = np.zeros(n_z)
    for i in range(horizon + 1):
        state_now[index(i, 0) : index(i, 0) + n] = q_way[i]
        state_now[index(i, 1) : index(i, 1) + n] = v_way[i]
        state_now[index(i, 2) : index(i, 2) + n] = a_way[i]
    for value, d_q, d_qd, d_qdd, target in (
        (cons.cone, cons.cone_dq, cons.cone_dqd, cons.cone_dqdd, settings.friction_buffer),
        (cons.normal_acceleration, cons.normal_dq, cons.normal_dqd, cons.normal_dqdd, settings.lift_off_epsilon),
    ):
        for p, (q_map, v_map, a_map) in enumerate(maps):
            jacobian = d_q[p] @ q_map + d_qd[p] @ v_map + d_qdd[p] @ a_map  # (m, n_z)
            jacobian[:, n_state] = 1.0
            rows.append(jacobian)
            low = target - value[p] + jacobian[:, :n_state] @ state_now[:n_state]
            lows.append(low)
            highs.append(low + 1e6)
            units.append(np.full(len(low), settings.friction_band_unit))
    sigma = np.zeros((1, n_z))
    sigma[0, n_state] = 1.0
    rows.append(sigma)
    lows.append([0.0])
    highs.append([1e6])
    units.append([0.0])  # always in the working set
    state_now[n_state] = 0.0
    matrix, low, high, unit = np.vstack(rows), np.concatenate(lows), np.concatenate(highs), np.concatenate(units)
    activity = matrix @ state_now
    working = np.minimum(activity - low, high - activity) <= settings.working_band * unit

    # Cost: the condensed one, through w = qdd_{1..H-1} / a_max.
    select = np.zeros((sqp.n_u + 1, n_z))
    for k in range(horizon - 1):
        select[k * n : (k + 1) * n, index(k + 1, 2) : index(k + 1, 2) + n] = np.diag(1.0 / sqp.a_max)
    select[sqp.n_u, n_state] = 1.0
    hessian_c, gradient_c = condensed_cost(sqp, u)
    hessian = select.T @ hessian_c @ select
    hessian[np.diag_indices(n_z)] += 1e-6  # positions and velocities carry no cost of their own
    return hessian, select.T @ gradient_c, np.vstack(equality), np.concatenate(rhs), matrix, low, high, select, working


def null_space(problem, sqp: SQPView):
    """The condensed problem in the goal rows' null space (w = w_goal + Z y), no equalities: the planner's form."""
    hessian, gradient, _, _, rows, low, high = problem[:7]
    n_u, basis = sqp.n_u, sqp.null_basis
    reduce = np.zeros((n_u + 1, basis.shape[1] + 1))  # (w, sigma) = reduce @ (y, sigma) + (w_goal, 0)
    reduce[:n_u, :-1], reduce[n_u, -1] = basis, 1.0
    shift = np.append(sqp.w_goal, 0.0)
    offset = rows @ shift
    return (
        (
            reduce.T @ hessian @ reduce,
            reduce.T @ (hessian @ shift + gradient),
            np.zeros((0, reduce.shape[1])),
            np.zeros(0),
            rows @ reduce,
            low - offset,
            high - offset,
            None,
            problem[8],
        ),
        reduce,
        shift,
    )


def restricted(problem):
    """The problem with only its working-set rows (the planner's strategy)."""
    working = problem[8]
    return problem[:4] + (problem[4][working], problem[5][working], problem[6][working])


def solve_dense(problem, repetitions):
    hessian, gradient, a, b, c, low, high = problem[:7]
    times, solution = [], None
    for _ in range(repetitions):
        qp = proxsuite.proxqp.dense.QP(hessian.shape[0], a.shape[0], c.shape[0], False)
        qp.settings.eps_abs = 1e-5
        start = time.perf_counter()
        qp.init(hessian, gradient, a, b, c, low, high)
        qp.solve()
        times.append(time.perf_counter() - start)
        solution = qp.results.x.copy()
    return float(np.median(times)), solution, str(qp.results.info.status)


def solve_sparse(problem, repetitions):
    hessian, gradient, a, b, c, low, high = problem[:7]
    matrices = [sp.csc_matrix(m) for m in (hessian, a, c)]
    times, solution = [], None
    for _ in range(repetitions):
        qp = proxsuite.proxqp.sparse.QP(hessian.shape[0], a.shape[0], c.shape[0])
        qp.settings.eps_abs = 1e-5
        start = time.perf_counter()
        qp.init(matrices[0], gradient, matrices[1], b, matrices[2], low, high)
        qp.solve()
        times.append(time.perf_counter() - start)
        solution = qp.results.x.copy()
    return float(np.median(times)), solution, str(qp.results.info.status)


def main() -> dict:
    robot = TrayRobot()
    planner = TransportPlanner(robot)
    q_start = robot.ik_tray_nearest(level_tray_pose((0.75, 0.30, 0.20)), seed=[0.55, -2.75, -1.07, -0.88, -1.57, -2.1])
    q_goal = robot.ik_tray_nearest(level_tray_pose((0.15, 0.80, 0.20)), seed=q_start)
    problem = TransportProblem(
        q_start, q_goal, [TransportedObject("cube", (0.0, 0.0, 0.025), 0.21)], FrictionModel.coulomb()
    )
    plan = planner.plan(problem)
    sqp = SQPView(planner, problem, q_start, q_goal, plan.t_step)
    u = plan.accelerations[1:-1]
    condensed = condensed_qp(sqp, u)
    full = full_state_qp(sqp, u)
    dense_time, dense_x, dense_status = solve_dense(condensed, 20)
    full_dense_time, full_dense_x, full_dense_status = solve_dense(full, 5)
    sparse_time, sparse_x, sparse_status = solve_sparse(full, 5)
    working_dense_time, working_dense_x, _ = solve_dense(restricted(condensed), 20)
    reduced, reduce, shift = null_space(condensed, sqp)
    reduced_time, reduced_y, reduced_status = solve_dense(reduced, 20)
    working_reduced_time, working_reduced_y, _ = solve_dense(restricted(reduced), 20)
    working_sparse_time, working_sparse_x, _ = solve_sparse(restricted(full), 5)
    select = full[7]
    report = {
        "benchmark": "one SQP subproblem (all rows), condensed dense vs full-state, solved cold",
        "t_step_s": plan.t_step,
        "condensed_dense": {
            "variables": int(condensed[0].shape[0]),
            "inequality_rows": int(condensed[4].shape[0]),
            "equality_rows": int(condensed[2].shape[0]),
            "median_ms": round(dense_time * 1e3, 2),
            "status": dense_status,
        },
        "condensed_null_space_dense": {
            "variables": int(reduced[0].shape[0]),
            "inequality_rows": int(reduced[4].shape[0]),
            "equality_rows": 0,
            "median_ms": round(reduced_time * 1e3, 2),
            "status": reduced_status,
            "solution_difference": float(np.abs(reduce @ reduced_y + shift - dense_x).max()),
        },
        "full_state_dense": {
            "variables": int(full[0].shape[0]),
            "equality_rows": int(full[2].shape[0]),
            "median_ms": round(full_dense_time * 1e3, 2),
            "status": full_dense_status,
            "solution_difference": float(np.abs(select @ full_dense_x - dense_x).max()),
        },
        "full_state_sparse": {
            "variables": int(full[0].shape[0]),
            "nonzeros_in_rows": int(np.count_nonzero(full[4])),
            "inequality_rows": int(full[4].shape[0]),
            "median_ms": round(sparse_time * 1e3, 2),
            "status": sparse_status,
            "solution_difference": float(np.abs(select @ sparse_x - dense_x).max()),
        },
        "working_set": {
            "condensed_dense_rows": int(condensed[8].sum()),
            "condensed_dense_median_ms": round(working_dense_time * 1e3, 2),
            "condensed_null_space_dense_median_ms": round(working_reduced_time * 1e3, 2),
            "condensed_null_space_solution_difference": float(
                np.abs(reduce @ working_reduced_y + shift - working_dense_x).max()
            ),
            "full_state_sparse_rows": int(full[8].sum()),
            "full_state_sparse_median_ms": round(working_sparse_time * 1e3, 2),
            "solution_difference": float(np.abs(select @ working_sparse_x - working_dense_x).max()),
        },
        "kept": "condensed dense in the goal's null space on a working set of rows (what the planner does)",
        "command": "python bench/bench_qp_formulations.py",
        "date": time.strftime("%Y-%m-%d"),
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(report, indent=2))
    return report


if __name__ == "__main__":
    main()
