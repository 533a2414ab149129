"""The SQP at one t_step: linearise, solve one warm-started QP, accept a fraction of its step.

Nonlinear constraints (friction cone and lift-off of every object) are linearised at the
iterate and made elastic with one shared slack sigma >= 0 under an exact l-infinity penalty
rho * sigma, so every QP stays feasible when the linearisations conflict; joint-space
constraints (limits, goal, rest) stay hard, so an infeasible QP proves the t_step infeasible at
once. A proximal term (on accelerations and waypoint positions) and a backtracking line search
on the merit f + rho * (max violation) keep steps where the linearisation holds. The proximal
weight works as an inverse trust-region radius: shrunk after a full step, grown after a
shortened one so that the next QP step is about as long as the accepted one, and grown by
proximal_failure_growth when no fraction of the QP step lowers the merit. The search minimises
jerk only as much as `search_jerk_weight` says; `polish` then lowers it further at the chosen
t_step while the trajectory stays feasible.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import numpy as np
import proxsuite
from numpy.typing import ArrayLike

from tray_transport.planning.constraints import StepConstraints
from tray_transport.planning.deadline import Deadline
from tray_transport.planning.grid import UnitStep
from tray_transport.planning.problem import StepResult, StepStatus
from tray_transport.planning.verification import Verification
from tray_transport.planning.working_set_qp import SLACK_REGULARISATION, TIMED_OUT, ReducedObjective, WorkingSetQP

MERIT_DECREASE = 1e-9  # a step must lower the merit by more than this (its rounding)
POLISH_ENOUGH = 1e-3  # polishing stops when an iteration lowers the jerk cost by less than this fraction


class FixedStepSQP:
    """The SQP at one t_step, over the constraints `constraints`, with the plan's QP and 500 Hz check."""

    def __init__(self, constraints: StepConstraints, qp: WorkingSetQP, verify: Verification, extra_points: list):
        self.c, self.qp, self.verify, self.extra_points = constraints, qp, verify, extra_points
        settings, t_step = constraints.settings, constraints.t
        self.settings = settings
        unit = UnitStep.cached(settings.horizon, constraints.n, settings.acceleration_limit, settings.jerk_limit)
        self.hessian_jerk = unit.hessian_jerk / t_step**2
        # Proximal metric: step length in scaled accelerations plus, weighted, in joint positions
        # at the waypoints; position changes tilt the tray, and that is where the
        # linearisation of the friction cone fails first.
        kappa = settings.position_proximal_weight * t_step**4
        self.proximal_metric = np.eye(constraints.n_u) + kappa * unit.position_gram
        # The QPs run in the null space of the goal and rest rows: w = w_goal + Z y meets them
        # exactly for every y, so each QP has 2n fewer variables, no equality rows, and the goal
        # holds to rounding whatever the QP's tolerance.
        self.null_basis = unit.null_basis
        self.w_goal = unit.goal_q @ np.linalg.solve(
            unit.goal_r.T, constraints.equality_rhs / np.repeat([t_step**2, t_step], constraints.n)
        )
        self.reduced_jerk = unit.reduced_hessian_jerk / t_step**2
        self.reduced_proximal = np.eye(unit.null_basis.shape[1]) + kappa * unit.reduced_position_gram
        self.jerk_weight = settings.search_jerk_weight
        self.deadline = Deadline()
        self._set_points()

    def _set_points(self) -> None:
        self.c.set_points(self.extra_points)
        self.qp.forget_iterate()

    def _jerk_cost(self, u) -> float:
        return float(np.sum(((self.c.grid.jerk @ u) / self.c.limits.j_max) ** 2))

    def _merit(self, u, values) -> float:
        return self.jerk_weight * self._jerk_cost(u) + self.settings.penalty * self.c.violation(values)

    def objective(self, u: np.ndarray, proximal: float) -> ReducedObjective:
        """The QP's cost at u: jerk_weight * jerk + proximal * proximal term + rho * sigma, reduced to (y, sigma)."""
        n_reduced = self.null_basis.shape[1]
        w = u.ravel() / self.c.scale
        hessian = np.zeros((n_reduced + 1, n_reduced + 1))
        hessian[:n_reduced, :n_reduced] = self.jerk_weight * self.reduced_jerk + proximal * self.reduced_proximal
        hessian[n_reduced, n_reduced] = SLACK_REGULARISATION
        gradient = np.zeros(n_reduced + 1)
        gradient[:n_reduced] = self.null_basis.T @ (
            self.jerk_weight * (self.hessian_jerk @ self.w_goal) + proximal * (self.proximal_metric @ (self.w_goal - w))
        )
        gradient[n_reduced] = self.settings.penalty if self.c.objects else 0.0
        return ReducedObjective(hessian, gradient, self.w_goal, self.null_basis)

    def _solve_qp(self, u, values, proximal, rows):
        start = np.append(u.ravel() / self.c.scale, self.c.violation(values))
        return self.qp.solve(self.objective(u, proximal), rows, start, self.deadline)

    def _line_search(self, u, step, accept: Callable) -> tuple[float, np.ndarray, object] | None:
        """The first of the line search fractions f whose u + f step `accept(f, u_try, values_try)`, or None."""
        for fraction in self.settings.line_search_fractions:
            u_try = u + fraction * step
            values_try = self.c.values(u_try)
            if accept(fraction, u_try, values_try):
                return fraction, u_try, values_try
        return None

    def _lowers_merit(self, merit_now: float, fraction: float, u_try, values_try) -> bool:
        """The SQP's acceptance: the merit falls, or the full step is feasible."""
        return self._merit(u_try, values_try) < merit_now - MERIT_DECREASE or (
            fraction == 1.0 and self.c.violation(values_try) == 0.0
        )

    def _lowers_jerk(self, cost: float, fraction: float, u_try, values_try) -> bool:
        """The polish's acceptance: feasible at the constraint points and less jerk."""
        return self.c.violation(values_try) == 0.0 and self._jerk_cost(u_try) < cost

    @staticmethod
    def _feasible(status: StepStatus, u, check, iterations: int = 0, qp_solves: int = 0) -> StepResult:
        return StepResult(status, status.value, iterations, qp_solves, u, check.min_margin, check.min_normal)

    def run(self, warm: ArrayLike, deadline: Deadline) -> StepResult:
        """The SQP from `warm` (K, 6) until feasible and verified at 500 Hz, judged infeasible, or `deadline`."""
        settings, c = self.settings, self.c
        self.deadline = deadline
        u = np.clip(np.asarray(warm, dtype=float).reshape(c.k, c.n), -c.limits.a_max, c.limits.a_max)
        values = c.values(u)
        if deadline.passed():
            return StepResult.of(StepStatus.TIME_LIMIT)
        if c.violation(values) == 0.0 and c.meets_joint_rows(u):
            # Already feasible (typically the last solution, slowed down): no QP needed.
            check = self.verify(u, c.t)
            if check.ok:
                return self._feasible(StepStatus.WARM_START_FEASIBLE, u, check)
        proximal = settings.proximal_weight
        iterations = qp_solves = verification_rounds = 0
        history: list[float] = []
        slack_history: list[float] = []
        while iterations < settings.max_sqp_iterations:
            if deadline.passed():
                return StepResult.of(StepStatus.TIME_LIMIT, iterations, qp_solves)
            iterations += 1
            rows = c.rows(u)
            accepted = None
            for _ in range(settings.qp_attempts):
                solution = self._solve_qp(u, values, proximal, rows)
                qp_solves += solution.solves
                if solution.status is TIMED_OUT:
                    return StepResult.of(StepStatus.TIME_LIMIT, iterations, qp_solves)
                if solution.status == proxsuite.proxqp.QPSolverOutput.PROXQP_PRIMAL_INFEASIBLE:
                    return StepResult.of(StepStatus.GOAL_UNREACHABLE, iterations, qp_solves)
                if not solution.solved:
                    proximal *= settings.proximal_failure_growth
                    continue
                sigma = solution.sigma
                if sigma > settings.infeasible_slack_at_once * settings.friction_buffer:
                    return StepResult.of(StepStatus.FRICTION_SLACK, iterations, qp_solves, f"{sigma:.3g} m/s^2")
                # Backtracking along the QP step on the merit f + rho * violation. Every point
                # of the segment satisfies the (linear) joint-space constraints if u does.
                step = (solution.w * c.scale).reshape(c.k, c.n) - u
                merit_now = self._merit(u, values)
                accepted = self._line_search(u, step, functools.partial(self._lowers_merit, merit_now))
                if accepted is not None:
                    fraction, u, values = accepted
                    # The proximal weight acts as an inverse trust-region radius: after a
                    # shortened step the next QP is asked for a step about as long as this one.
                    factor = settings.proximal_shrink if fraction == 1.0 else settings.proximal_growth / fraction
                    proximal = max(settings.proximal_weight, proximal * factor)
                    break
                proximal *= settings.proximal_failure_growth
            if accepted is None:
                return StepResult.of(StepStatus.NO_DESCENT, iterations, qp_solves)

            current = c.violation(values)
            # A warm start may break the joint-space rows (accelerations clipped, jerk grown by
            # the rescaling); a fraction of the QP step then still breaks them a little.
            if current == 0.0 and c.meets_joint_rows(u):
                if deadline.passed():
                    return StepResult.of(StepStatus.TIME_LIMIT, iterations, qp_solves)
                check = self.verify(u, c.t)
                if check.ok:
                    return self._feasible(StepStatus.FEASIBLE, u, check, iterations, qp_solves)
                verification_rounds += 1
                if verification_rounds > settings.max_verification_rounds:
                    return StepResult.of(StepStatus.CHECK_FAILS, iterations, qp_solves)
                self.extra_points.extend(check.points.tolist())
                self._set_points()
                values = c.values(u)
                history.clear()
                slack_history.clear()
                continue
            history.append(current)
            window = settings.stall_iterations
            if len(history) >= window and current > settings.stall_ratio * history[-window]:
                return StepResult.of(StepStatus.STALLED, iterations, qp_solves, f"{current:.3g} m/s^2")
            # Even the linearised constraints cannot be met, iteration after iteration: the
            # slack the QP needs stays above the margin it was asked for.
            slack_history.append(sigma)
            needed = settings.infeasible_slack_iterations
            if (
                len(slack_history) >= needed
                and min(slack_history[-needed:]) > settings.infeasible_slack_buffers * settings.friction_buffer
            ):
                return StepResult.of(StepStatus.FRICTION_SLACK, iterations, qp_solves, f"{sigma:.3g} m/s^2")
        return StepResult.of(
            StepStatus.ITERATION_LIMIT, iterations, qp_solves, f"{settings.max_sqp_iterations} SQP iterations"
        )

    def polish(self, u: np.ndarray, deadline: Deadline) -> StepResult | None:
        """Lower the jerk of a feasible u at this t_step, keeping it feasible (the paper's cost).

        Returns the polished u verified at 500 Hz, or None if nothing improved.
        """
        settings, c = self.settings, self.c
        self.deadline = deadline
        self.jerk_weight = 1.0
        values = c.values(u)
        start_cost = cost = self._jerk_cost(u)
        proximal = settings.proximal_weight
        for _ in range(settings.polish_iterations):
            if deadline.passed():
                break
            solution = self._solve_qp(u, values, proximal, c.rows(u))
            if not solution.solved:
                break
            step = (solution.w * c.scale).reshape(c.k, c.n) - u
            accepted = self._line_search(u, step, functools.partial(self._lowers_jerk, cost))
            if accepted is None:
                break
            _, u_try, values_try = accepted
            improvement = cost - self._jerk_cost(u_try)
            u, values, cost = u_try, values_try, self._jerk_cost(u_try)
            if improvement < POLISH_ENOUGH * start_cost:
                break
        if cost >= start_cost or deadline.passed():
            return None
        check = self.verify(u, c.t)
        return self._feasible(StepStatus.FEASIBLE, u, check) if check.ok else None
