"""Time-optimal transport planning: a GOMP-FIT-style SQP on ProxSuite inside a t_step search.

The trajectory has H+1 waypoints a step t_step apart (planning.grid); the SQP at one t_step
(planning.fixed_step_sqp) finds a trajectory that meets every constraint or judges the t_step
infeasible, and its result is verified at 500 Hz (planning.verification).

Time search: t_step is bisected between 0 and `initial_t_step` (0.25 s) until it changes by
less than `t_step_tolerance` (50 us); the smallest feasible t_step wins. A t_step below the
joint-limit bound (Ruckig's time-optimal rest-to-rest time of the slowest joint under the
acceleration and jerk limits, divided by H) is known infeasible without running the SQP,
which gives the same answer as the plain bisection with fewer SQPs. Each SQP starts from the
last feasible solution rescaled in time (same path, accelerations times (t_old / t_new)^2). A
requested duration below that bound is refused at once, without an SQP.

Time limit: the deadline is checked before every QP, every linearisation and every 500 Hz
check, so a plan ends at most one of those past `max_planning_time`. When it ends the search,
the fastest verified trajectory found so far is returned (anytime) with `time_optimal` False
and the bracket [duration_infeasible_below, duration] the optimum lies in; a plan fails on
time only when it found nothing feasible.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import ruckig

from tray_transport.model.robot import TrayRobot
from tray_transport.planning.constraints import StepConstraints
from tray_transport.planning.deadline import Deadline
from tray_transport.planning.fixed_step_sqp import FixedStepSQP
from tray_transport.planning.grid import Grid, UnitStep
from tray_transport.planning.problem import PlanOutcome, PlanResult, StepResult, StepStatus, TransportProblem
from tray_transport.planning.settings import PlannerSettings
from tray_transport.planning.verification import Verification, sample_motion
from tray_transport.planning.working_set_qp import WorkingSetQP

# The joint-limit bound takes the velocity limit this much larger than the planner's: velocity
# rows hold at the constraint points and 500 Hz samples, not in between, so a trajectory may
# exceed the limit slightly between them and the bound must stay below every such trajectory.
BOUND_VELOCITY_FACTOR = 1.05
TIME_LIMIT = StepStatus.TIME_LIMIT.value


def joint_limit_bound(robot: TrayRobot, settings: PlannerSettings, q_start: np.ndarray, q_goal: np.ndarray) -> float:
    """A lower bound on the duration (s): the slowest joint's rest-to-rest time-optimal move (Ruckig)."""
    n = len(robot.joint_names)
    otg, trajectory, params = ruckig.Ruckig(n), ruckig.Trajectory(n), ruckig.InputParameter(n)
    params.current_position, params.target_position = q_start.tolist(), q_goal.tolist()
    params.max_velocity = (BOUND_VELOCITY_FACTOR * settings.velocity_scale * robot.velocity_limit).tolist()
    params.max_acceleration = [settings.acceleration_limit] * n
    params.max_jerk = [settings.jerk_limit] * n
    params.synchronization = ruckig.Synchronization.No
    if otg.calculate(params, trajectory) not in (ruckig.Result.Working, ruckig.Result.Finished):
        return 0.0
    return float(max(trajectory.independent_min_durations))


def minimum_jerk_guess(horizon: int, q_start: np.ndarray, q_goal: np.ndarray, t_step: float) -> np.ndarray:
    """Accelerations (K, 6) rad/s^2 of a minimum-jerk joint move over the horizon at the waypoints."""
    tau = np.arange(1, horizon) / horizon
    duration = horizon * t_step
    dds = (60 * tau - 180 * tau**2 + 120 * tau**3) / duration**2
    return dds[:, None] * (q_goal - q_start)[None, :]


@dataclasses.dataclass
class SearchTotals:
    """The work of one plan's search: SQP iterations, QPs and t_step values tried."""

    iterations: int = 0
    qp_solves: int = 0
    steps: int = 0

    def add(self, step: StepResult) -> None:
        self.iterations += step.iterations
        self.qp_solves += step.qp_solves
        self.steps += 1


class TransportPlanner:
    """Plans transports for one robot with one set of settings (one plan at a time)."""

    def __init__(self, robot: TrayRobot | None = None, settings: PlannerSettings | None = None):
        self.robot = robot or TrayRobot()
        self.settings = settings or PlannerSettings()
        self.n_joints = len(self.robot.joint_names)
        self.qp = WorkingSetQP(self.settings)
        # Built here, not in the first plan's time (100+ ms on a loaded machine).
        UnitStep.cached(
            self.settings.horizon, self.n_joints, self.settings.acceleration_limit, self.settings.jerk_limit
        )

    def plan(self, problem: TransportProblem) -> PlanResult:
        """The fastest (or the requested-duration) trajectory; never raises for infeasibility.

        The time limit (problem.max_planning_time, capped by settings.max_planning_time) is
        checked before every QP, linearisation and 500 Hz check, so a plan overruns it by at
        most one of those. When it ends the search, the fastest verified trajectory found so
        far is returned with success, time_optimal False and the bracket the optimum lies in;
        a plan fails on time only when nothing feasible was found.
        """
        deadline = Deadline()
        requested_limit = problem.max_planning_time
        if not (math.isfinite(requested_limit) and requested_limit >= 0.0):
            return PlanResult(
                False, f"max_planning_time must be >= 0 s (0: the planner's default), got {requested_limit}"
            )
        time_limit = self.settings.max_planning_time
        if requested_limit > 0:
            time_limit = min(requested_limit, time_limit)
        deadline.limit(time_limit)
        q_start = np.asarray(problem.q_start, dtype=float)
        q_goal = np.asarray(problem.q_goal, dtype=float)
        for name, q in (("start", q_start), ("goal", q_goal)):
            if q.shape != (self.n_joints,) or not np.all(np.isfinite(q)):
                return PlanResult(False, f"{name} configuration must be {self.n_joints} finite joint angles")
            if np.any(q < self.robot.lower) or np.any(q > self.robot.upper):
                return PlanResult(False, f"{name} configuration is outside the joint limits")
        self.qp.reset()
        return _Search(self, problem, q_start, q_goal, deadline, time_limit).run()

    def joint_limit_bound(self, q_start: np.ndarray, q_goal: np.ndarray) -> float:
        """A lower bound on the duration (s): the slowest joint's rest-to-rest time-optimal move."""
        return joint_limit_bound(self.robot, self.settings, q_start, q_goal)

    def states(self, q_start: np.ndarray, u: np.ndarray, t_step: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, qd, qdd) at the H+1 waypoints for the free accelerations u (K, 6)."""
        return Grid(self.settings.horizon, t_step).states(q_start, u)

    def sample(
        self, q_start: np.ndarray, u: np.ndarray, t_step: float, rate: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The executed motion (times, q, qd, qdd) at `rate` Hz from 0 to the end."""
        return sample_motion(self.settings.horizon, q_start, u, t_step, rate)


class _Search:
    """One plan: the t_step search over fixed-step SQPs, and the result it ends with."""

    def __init__(self, planner: TransportPlanner, problem, q_start, q_goal, deadline: Deadline, time_limit: float):
        self.planner, self.settings, self.problem = planner, planner.settings, problem
        self.q_start, self.q_goal, self.deadline, self.time_limit = q_start, q_goal, deadline, time_limit
        self.verify = Verification(planner.robot, self.settings, problem, q_start)
        self.extra_points: list[float] = []  # constraint points the 500 Hz checks added, for every t_step
        self.totals = SearchTotals()

    def sqp(self, t_step: float) -> FixedStepSQP:
        constraints = StepConstraints(
            self.planner.robot, self.settings, self.problem, self.q_start, self.q_goal, t_step
        )
        return FixedStepSQP(constraints, self.planner.qp, self.verify, self.extra_points)

    def attempt(self, t_step: float, warm: np.ndarray) -> StepResult:
        if self.deadline.passed():
            return StepResult.of(StepStatus.TIME_LIMIT)
        step = self.sqp(t_step).run(warm, self.deadline)
        self.totals.add(step)
        return step

    def guess(self, t_step: float) -> np.ndarray:
        return minimum_jerk_guess(self.settings.horizon, self.q_start, self.q_goal, t_step)

    def result(
        self, outcome: PlanOutcome, message: str, t_step=math.nan, step: StepResult | None = None, below: float = 0.0
    ) -> PlanResult:
        plan = PlanResult(
            outcome in (PlanOutcome.TIME_OPTIMAL, PlanOutcome.BEST_FOUND, PlanOutcome.REQUESTED_DURATION),
            message,
            planning_time=self.deadline.elapsed(),
            sqp_iterations=self.totals.iterations,
            qp_solves=self.totals.qp_solves,
            search_steps=self.totals.steps,
            time_optimal=outcome is PlanOutcome.TIME_OPTIMAL,
            duration_infeasible_below=below,
            outcome=outcome,
        )
        if step is not None and step.u is not None:
            plan.t_step = t_step
            plan.positions, plan.velocities, plan.accelerations = self.planner.states(self.q_start, step.u, t_step)
            # The QP meets the goal to ~1e-9; the controller wants an exact stop at the end.
            plan.positions[-1], plan.velocities[-1], plan.accelerations[-1] = self.q_goal, 0.0, 0.0
            plan.min_friction_margin, plan.min_normal_acceleration = step.min_margin, step.min_normal
        return plan

    def requested(self, duration: float, t_step: float, step: StepResult, bound: float) -> PlanResult:
        if step.feasible:
            return self.result(
                PlanOutcome.REQUESTED_DURATION, f"planned the requested {duration:.4f} s", t_step, step, bound
            )
        if step.status is StepStatus.TIME_LIMIT:
            message = f"{TIME_LIMIT} ({self.time_limit:g} s) before a trajectory of {duration:.4f} s was found"
            return self.result(PlanOutcome.TIME_LIMIT, message, below=bound)
        message = f"no trajectory of {duration:.4f} s satisfies the constraints: {step.message}"
        return self.result(PlanOutcome.INFEASIBLE, message, below=bound)

    def run(self) -> PlanResult:
        settings, problem, horizon = self.settings, self.problem, self.settings.horizon
        if problem.duration < 0 or not math.isfinite(problem.duration):
            message = f"duration must be >= 0 s (0: time-optimal), got {problem.duration}"
            return self.result(PlanOutcome.INVALID_REQUEST, message)
        bound = joint_limit_bound(self.planner.robot, settings, self.q_start, self.q_goal)  # s, none is shorter
        target = problem.duration / horizon  # 0: time-optimal
        if target > 0:
            if problem.duration < bound:
                message = (
                    f"no trajectory of {problem.duration:.4f} s satisfies the constraints: the joint limits need at "
                    f"least {bound:.4f} s (the slowest joint's time-optimal rest-to-rest move)"
                )
                return self.result(PlanOutcome.INFEASIBLE, message, below=bound)
            # The requested duration straight from the initial guess; near the fastest possible
            # duration that SQP may not find a feasible point, and the search below shrinks to
            # it from a feasible longer trajectory instead (the paper: "stop shrinking there").
            step = self.attempt(target, self.guess(target))
            if step.feasible or target >= settings.initial_t_step or step.status is StepStatus.TIME_LIMIT:
                return self.requested(problem.duration, target, step, bound)

        high = settings.initial_t_step
        best = self.attempt(high, self.guess(high))
        if not best.feasible:
            if best.status is StepStatus.TIME_LIMIT:
                message = f"{TIME_LIMIT} ({self.time_limit:g} s) before any feasible trajectory was found"
                return self.result(PlanOutcome.TIME_LIMIT, message)
            message = f"no feasible trajectory even at t_step = {high} s: {best.message}"
            return self.result(PlanOutcome.INFEASIBLE, message)
        best_t, low = high, target
        bound_step = bound / horizon
        timed_out = False
        while high - low >= settings.t_step_tolerance:
            mid = 0.5 * (low + high)
            if mid < bound_step:  # provably infeasible: no SQP needed
                low = mid
                continue
            step = self.attempt(mid, best.u * (best_t / mid) ** 2)
            if step.status is StepStatus.TIME_LIMIT:
                timed_out = True
                break
            if step.feasible:
                best, best_t, high = step, mid, mid
            else:
                low = mid
        return self.finish(best, best_t, low, bound, timed_out)

    def finish(self, best: StepResult, best_t: float, low: float, bound: float, timed_out: bool) -> PlanResult:
        """The plan from the search's bracket [low, best_t]: anytime, the requested duration, or polished."""
        settings, problem, horizon = self.settings, self.problem, self.settings.horizon
        target = problem.duration / horizon
        infeasible_below = max(low * horizon, bound)
        if timed_out:
            if target > 0:
                message = (
                    f"{TIME_LIMIT} ({self.time_limit:g} s) before a trajectory of the requested {problem.duration:.4f} "
                    f"s was found; the fastest feasible one found takes {best_t * horizon:.4f} s"
                )
                # The search stopped above the request: only the bound is known.
                return self.result(PlanOutcome.TIME_LIMIT, message, below=bound)
            message = (
                f"not proven time-optimal: {TIME_LIMIT} ({self.time_limit:g} s) before the search converged; the "
                f"fastest lies in [{infeasible_below:.4f}, {best_t * horizon:.4f}] s"
            )
            return self.result(PlanOutcome.BEST_FOUND, message, best_t, best, infeasible_below)
        if target > 0:  # the requested duration itself, from the feasible trajectory just above it
            step = self.attempt(target, best.u * (best_t / target) ** 2)
            return self.requested(problem.duration, target, step, bound)
        polished = self.sqp(best_t).polish(best.u, self.deadline)
        if polished is not None:
            best = dataclasses.replace(
                best, u=polished.u, min_margin=polished.min_margin, min_normal=polished.min_normal
            )
        message = f"time-optimal within {settings.t_step_tolerance * 1e6:.0f} us per step"
        return self.result(PlanOutcome.TIME_OPTIMAL, message, best_t, best, infeasible_below)
