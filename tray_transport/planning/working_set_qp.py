"""The SQP's QP: dense ProxSuite on a working set of its rows, warm-started from the last solution.

The QP is posed in (w, sigma) but solved in (y, sigma) with w = w_goal + Z y: the goal and rest
rows are eliminated (Z spans their null space), so ProxSuite sees inequality rows only.

Each QP holds only a working set of its rows: those within `working_band` of their bounds (at
the warm start), those with a nonzero multiplier in the last solve, and any that the last
solution violated (found by checking every row, then re-solving). The QP is convex, so the
working-set solution that satisfies every row is the full QP's solution.

The lifecycle follows proxsuite's examples/python/update_dense_qp_ws_previous_result.py: each
solve is warm-started (InitialGuess.WARM_START) from the previous solution's x and multipliers.
The working set changes the QP's row count, so every solve builds a new dense QP of that size;
the warm start carries over in the multipliers of every row, kept here:
- `iterate`: x and every row's multiplier after the last solve of the current rows (one
  linearisation's point set at one t_step); forgotten when the rows change meaning.
- `carried`: every row's multipliers of the last QP solved at any t_step of this plan: the
  first QP of the next t_step starts from them, where the rows are the same constraints.
ProxSuite's warm start needs the multipliers of every inequality; box constraints cannot be warm
started in proxsuite 0.8, so the acceleration limits are ordinary rows.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import proxsuite

from tray_transport.planning.constraints import QPRows
from tray_transport.planning.deadline import Deadline
from tray_transport.planning.settings import PlannerSettings

# A row the QP solution breaks by more than this many of its units joins the working set.
VIOLATION_TOLERANCE = 1e-6
# The slack's own Hessian entry: makes the QP strictly convex in sigma (its cost is linear).
SLACK_REGULARISATION = 1e-6
TIMED_OUT = "timed out"  # the status of a QP not started because the deadline had passed


@dataclasses.dataclass
class QPSolution:
    """A QP's status (ProxSuite's, or TIMED_OUT), its w (K n) and sigma when solved, and the solves it took."""

    status: object
    w: np.ndarray | None
    sigma: float | None
    solves: int

    @property
    def solved(self) -> bool:
        return self.w is not None


@dataclasses.dataclass(frozen=True)
class ReducedObjective:
    """The QP's cost in w: 1/2 w' H w + g' w, given as its reduction to y (and sigma) with w = w_goal + Z y."""

    hessian: np.ndarray  # (n_y + 1, n_y + 1), sigma last
    gradient: np.ndarray  # (n_y + 1,)
    w_goal: np.ndarray  # (K n,)
    basis: np.ndarray  # Z (K n, n_y)


class WorkingSetQP:
    """Warm-started working-set QPs, one plan at a time (`reset` at its start)."""

    def __init__(self, settings: PlannerSettings):
        self.settings = settings
        self.carried: np.ndarray | None = None
        self.iterate: tuple[np.ndarray, np.ndarray] | None = None

    def reset(self) -> None:
        """A new plan: nothing to warm-start from."""
        self.carried = self.iterate = None

    def forget_iterate(self) -> None:
        """The rows change (new points or a new t_step): the next solve starts from `carried`."""
        self.iterate = None

    def solve(self, objective: ReducedObjective, rows: QPRows, start: np.ndarray, deadline: Deadline) -> QPSolution:
        """The QP's solution in (w, sigma); `start` (w, sigma) is its initial guess when no iterate is kept."""
        settings = self.settings
        low, high, unit = rows.low, rows.high, rows.unit
        basis, w_goal = objective.basis, objective.w_goal
        n_u, n_reduced = basis.shape
        if self.iterate is None or len(self.iterate[1]) != len(low):
            inherited = self.carried
            cold = inherited is None or len(inherited) != len(low)
            # Multipliers of the last t_step's QP, where the rows are the same constraints.
            self.iterate = (start, np.zeros(len(low)) if cold else inherited)
        else:
            cold = False
        x_guess, z_full = self.iterate
        activity = rows.activity(x_guess)
        slack = np.minimum(activity - low, high - activity) / unit
        working = (slack < settings.working_band) | (z_full != 0.0)
        working[-1] = True  # sigma >= 0
        solves = 0
        for _ in range(settings.working_set_rounds):
            if deadline.passed():
                self.iterate = None
                return QPSolution(TIMED_OUT, None, None, solves)
            selected = rows.select(working)
            offset = selected[:, :n_u] @ w_goal  # what w_goal contributes to each selected row
            reduced_rows = np.empty((len(selected), n_reduced + 1))
            reduced_rows[:, :n_reduced] = selected[:, :n_u] @ basis
            reduced_rows[:, n_reduced] = selected[:, n_u]
            qp = proxsuite.proxqp.dense.QP(n_reduced + 1, 0, int(working.sum()), False)
            qp.settings.eps_abs = settings.qp_eps_abs
            qp.settings.max_iter = settings.qp_max_iterations
            qp.settings.preconditioner_max_iter = settings.qp_equilibration_iterations
            qp.init(
                objective.hessian,
                objective.gradient,
                None,
                None,
                reduced_rows,
                low[working] - offset,
                high[working] - offset,
            )
            if cold:
                qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.NO_INITIAL_GUESS
                qp.solve()
            else:
                qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START
                qp.solve(np.append(basis.T @ (x_guess[:n_u] - w_goal), x_guess[n_u]), None, z_full[working])
            solves += 1
            status = qp.results.info.status
            if status != proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED:
                self.iterate = None
                return QPSolution(status, None, None, solves)
            x = np.append(w_goal + basis @ qp.results.x[:n_reduced], qp.results.x[n_reduced])
            activity = rows.activity(x)
            violated = (
                (activity < low - VIOLATION_TOLERANCE * unit) | (activity > high + VIOLATION_TOLERANCE * unit)
            ) & ~working
            z_full = np.zeros(len(low))
            z_full[working] = qp.results.z
            x_guess, cold = x, False
            if not np.any(violated):
                self.iterate = (x_guess, z_full)
                self.carried = z_full
                return QPSolution(status, x[:n_u], x[n_u], solves)
            working |= violated
        self.iterate = None
        return QPSolution(proxsuite.proxqp.QPSolverOutput.PROXQP_MAX_ITER_REACHED, None, None, solves)
