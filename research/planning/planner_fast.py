"""Time-optimal transport planning: a GOMP-FIT-style SQP on ProxSuite inside a t_step search.

The trajectory has H+1 waypoints x_i = [q_i, qd_i, qdd_i] a step t apart (H = 32). Between
waypoints the jerk is constant, so

    qdd_{i+1} = qdd_i + t j_i,      j_i = (qdd_{i+1} - qdd_i) / t
    qd_{i+1}  = qd_i + t (qdd_i + qdd_{i+1}) / 2
    q_{i+1}   = q_i + t qd_i + t^2 (qdd_i / 3 + qdd_{i+1} / 6).

This is the paper's state and jerk definition with the integration made exact for the
motion between waypoints: the joint trajectory controller's quintic through consecutive
(q, qd, qdd) points reproduces exactly this piecewise cubic, so what the planner checks is
what the robot executes. (The paper's q_{i+1} = q_i + t qd_i + t^2 qdd_i / 2 with
qd_{i+1} = qd_i + t qdd_i is not the motion any interpolation of its points executes; the
quintic then overshoots the waypoint accelerations and about half of the 500 Hz samples
broke the friction cone in a first implementation.)

Condensing: the robot starts and ends at rest (qd_0 = qdd_0 = qd_H = qdd_H = 0), so the free
variables are u = (qdd_1 ... qdd_{H-1}) and every state is an affine map of u. The goal and
rest rows (q_H = q_goal, qd_H = 0) are eliminated: u ranges over their affine set
w_goal + Z y, so each QP is dense in 6(H-1) - 12 + 1 variables with inequality rows only,
solved by ProxSuite and warm-started from the previous iterate.

Nonlinear constraints (friction cone and lift-off of every object) are linearised at the
iterate and made elastic with one shared slack sigma >= 0 under an exact l-infinity penalty
rho * sigma, so every QP stays feasible when the linearisations conflict; joint-space
constraints (limits, goal, rest) stay hard, so an infeasible QP proves the t_step
infeasible at once. A proximal term (on accelerations and waypoint positions) and a
backtracking line search on the merit f + rho * (max violation) keep steps where the
linearisation holds. The proximal weight works as an inverse trust-region radius: halved
after a full step, grown after a shortened one so that the next QP step is about as long as
the accepted one, and grown tenfold when no fraction of the QP step lowers the merit. The
search itself minimises jerk only as much as `search_jerk_weight` says; at the chosen t_step
the jerk is then lowered further while the trajectory stays feasible.

Friction is enforced at the waypoints and at `interior_points` evenly spaced points in every
step, and the accepted trajectory is verified at the controller's 500 Hz: a violating sample
becomes a constraint point of its own and the SQP continues, so a returned trajectory has no
violation at 500 Hz by construction.

Time search: t_step is bisected between 0 and `initial_t_step` (0.25 s) until it changes by
less than 50 us; the smallest feasible t_step wins. A t_step below the joint-limit bound
(Ruckig's time-optimal rest-to-rest time of the slowest joint under the acceleration and
jerk limits, divided by H) is known infeasible without running the SQP, which gives the same
answer as the plain bisection with fewer SQPs. Each SQP starts from the last feasible
solution rescaled in time (same path, accelerations times (t_old / t_new)^2). A requested
duration below that bound is refused at once, without an SQP.

Time limit: the deadline is checked before every QP, every linearisation and every 500 Hz
check, so a plan ends at most one of those past `max_planning_time`. When it ends the search,
the fastest verified trajectory found so far is returned (anytime) with `time_optimal` False
and the bracket [duration_infeasible_below, duration] the optimum lies in; a plan fails on
time only when it found nothing feasible.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time

import numpy as np
import proxsuite
import ruckig

from tray_transport.friction import (
    LIFT_OFF_EPSILON,
    FrictionModel,
    TransportedObject,
    cone_function,
    contact_terms,
    friction_constraints,
    friction_margin,
    inertial_kinematics,
)
from research.planning import batched_kinematics, friction_rows
from tray_transport.robot import TrayRobot
from tray_transport.trajectory import JointTrajectoryData

_TIME_LIMIT = "planning time limit reached"
_TIMED_OUT = "timed out"  # the QP status of a QP not started because the deadline had passed
_ONE_SIDED = 1e6  # the upper bound of one-sided rows (ProxSuite wants finite bounds)


def _setting(default, description: str, low=None, high=None):
    """A PlannerSettings field: its default, what it means (with its unit) and its closed range."""
    return dataclasses.field(default=default, metadata={"description": description, "range": (low, high)})


@dataclasses.dataclass
class PlannerSettings:
    """The planner's parameters: the one list planner_node declares its ROS parameters from.

    Each field's metadata carries its description (with the unit) and its closed range
    (low, high; None: unbounded), which planner_node gives its parameter descriptor and which
    construction checks (ValueError). config/planner.yaml only overrides these defaults.
    """

    horizon: int = _setting(32, "H, steps of the trajectory (the paper: 32)", 4, 256)
    initial_t_step: float = _setting(0.25, "Upper end of the t_step search, s (the paper: 0.25)", 1e-3, 10.0)
    t_step_tolerance: float = _setting(
        50e-6, "The search stops when its t_step bracket is narrower than this, s", 1e-7, 0.1
    )
    acceleration_limit: float = _setting(10.0, "Joint acceleration limit, rad/s^2 (every joint)", 1e-2, 1e3)
    jerk_limit: float = _setting(100.0, "Joint jerk limit, rad/s^3 (every joint)", 1e-1, 1e5)
    velocity_scale: float = _setting(
        1.0, "Fraction of the URDF joint velocity limits used (pi rad/s on a UR5e)", 1e-2, 1.0
    )
    interior_points: int = _setting(1, "Friction constraint points inside every step", 0, 16)
    friction_buffer: float = _setting(0.02, "The linearised cone asks for at least this margin, m/s^2", 0.0, 1.0)
    lift_off_epsilon: float = _setting(LIFT_OFF_EPSILON, "Lower bound on the normal acceleration a.n, m/s^2", 0.0, 9.0)
    penalty: float = _setting(1e2, "Exact-penalty weight rho on the shared friction slack, per m/s^2", 1e-3, 1e6)
    proximal_weight: float = _setting(
        1.0, "Weight of the proximal term ||(u - u_k) / a_max||^2 + kappa ||q - q_k||^2, and its floor", 1e-6, 1e6
    )
    proximal_shrink: float = _setting(0.5, "Factor of the proximal weight after a full QP step was accepted", 1e-2, 1.0)
    proximal_growth: float = _setting(
        1.5, "After a step shortened to fraction f the proximal weight grows by proximal_growth / f", 1.0, 100.0
    )
    position_proximal_weight: float = _setting(
        10.0, "kappa: proximal weight of waypoint position changes, per rad^2", 0.0, 1e6
    )
    max_sqp_iterations: int = _setting(
        15, "SQP iterations allowed at one t_step (25 finds up to 2 % shorter durations at 1.5-3x the time)", 1, 1000
    )
    search_jerk_weight: float = _setting(
        1.0, "Jerk cost weight while searching t_step (0: feasibility only)", 0.0, 1e3
    )
    polish_iterations: int = _setting(8, "Jerk-minimising SQP iterations at the final t_step", 0, 1000)
    line_search_fractions: tuple[float, ...] = _setting(
        (1.0, 0.5, 0.25, 0.125), "Fractions of the QP step the line search tries in turn, each in (0, 1]"
    )
    infeasible_slack_iterations: int = _setting(
        2, "QPs in a row needing more than infeasible_slack_buffers of slack: the t_step is infeasible", 1, 100
    )
    infeasible_slack_buffers: float = _setting(
        1.0, "That slack, in friction buffers (more: the cone fails at zero margin)", 0.0, 1e3
    )
    infeasible_slack_at_once: float = _setting(
        10.0, "One QP needing more than this many friction buffers of slack: the t_step is infeasible", 0.0, 1e4
    )
    max_verification_rounds: int = _setting(4, "500 Hz checks that may add constraint points, per t_step", 0, 100)
    check_rate: float = _setting(
        500.0, "Rate of the final check of the executed motion, Hz (the controller's)", 50.0, 1e5
    )
    max_planning_time: float = _setting(
        10.0, "Planning time limit, s: then the best feasible trajectory found is returned, flagged not time-optimal",
        1e-3, 3600.0,
    )
    qp_eps_abs: float = _setting(1e-5, "ProxSuite's absolute tolerance (rows carry 1e-3 margins)", 1e-12, 1e-2)
    qp_equilibration_iterations: int = _setting(
        5, "ProxSuite's Ruiz equilibration passes per QP (1 and 10 made some unconstrained QPs 3x slower)", 0, 100
    )
    working_band: float = _setting(
        0.15, "QP rows this close to their bound (in their unit) enter the working set", 0.0, 1e3
    )
    friction_band_unit: float = _setting(1.0, "Unit of the friction rows' slack for the working band, m/s^2", 1e-6, 1e6)

    def __post_init__(self):
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            low, high = field.metadata["range"]
            if (low is not None and not value >= low) or (high is not None and not value <= high):
                raise ValueError(f"planner setting {field.name} = {value} is outside [{low}, {high}]")
        self.line_search_fractions = tuple(float(f) for f in self.line_search_fractions)
        if not self.line_search_fractions or not all(0.0 < f <= 1.0 for f in self.line_search_fractions):
            raise ValueError(f"line_search_fractions must be fractions in (0, 1], got {self.line_search_fractions}")


@dataclasses.dataclass(frozen=True)
class FastOptions:
    """The prototype's changes, each switchable to measure its effect (research only; not settings).

    The defaults are the changes that keep the search's decisions: on the benchmark's 43
    time-optimal tasks they return the durations of the planner on main, bit for bit.

    qp_max_iter: ProxSuite's iteration cap; every QP that converged on the benchmark took at most
    55 iterations (17 outer), and every one that reached 100 ran on to the cap of 1000 and failed.
    cached_point_maps: the state maps of the constraint points at t_step = 1 s are cached per
    point set and scaled (positions t^2, velocities t), instead of rebuilt at every t_step.
    lean_friction_rows: the friction rows, their Jacobians and the line search's values by
    research.planning.friction_rows (in the tray's axes; equal to friction.py's to ~1e-15).
    fast_verification: the 500 Hz check samples the piecewise cubic from the waypoint states and
    evaluates the kinematics by research.planning.batched_kinematics (component-major arrays).
    split_rows: the linear rows are not copied into every linearisation's row matrix, and w_goal's
    share of a row is computed for the working rows only.

    Off by default, because they change the search's path and with it the durations (by up to
    +-10 % per task, as much as the planner on main moves under a 0.04 % change of initial_t_step):
    project_initial_guess: the minimum-jerk guess is projected onto the goal and rest rows
    (w = w_goal + Z Z' (w - w_goal)), so that a guess already feasible needs no QP.
    safe_upper_bracket: the search starts at the shortest t_step (a geometric scan from the
    joint-limit bound, factor safe_scan_factor) at which the projected guess meets every constraint
    at the constraint points, instead of at initial_t_step; initial_t_step stays the fallback.
    solution_cache: a SolutionCache of earlier time-optimal plans; a similar request's search starts
    from the nearest one's t_step (bracket cache_bracket wide, doubling) and its solution.
    """

    qp_max_iter: int = 100
    project_initial_guess: bool = False
    safe_upper_bracket: bool = False
    safe_scan_factor: float = 1.25
    cached_point_maps: bool = True
    lean_friction_rows: bool = True
    solution_cache: bool = False
    fast_verification: bool = True
    split_rows: bool = True
    cache_bracket: float = 0.02


@dataclasses.dataclass
class _CachedPlan:
    q_start: np.ndarray
    q_goal: np.ndarray
    friction: str
    mu_min: float
    t_step: float
    u: np.ndarray


class SolutionCache:
    """The last time-optimal plans (joint endpoints, t_step, free accelerations), for similar requests.

    A workcell repeats similar transports: the nearest cached plan (same friction model; distance: the
    largest joint change of start and goal, rad, plus 2 |ln(mu_min / mu_min')|; at most max_distance)
    gives the next search its bracket and warm start. Only speed and the search's path depend on it:
    every returned trajectory is still solved and verified for its own request.
    """

    def __init__(self, size: int = 32, max_distance: float = 0.5):
        self.size, self.max_distance = size, max_distance
        self.plans: list[_CachedPlan] = []

    @staticmethod
    def _key(problem) -> tuple[str, float]:
        mu_min = min((o.mu_s for o in problem.objects), default=1.0)
        return ("none" if problem.friction is None else problem.friction.name, mu_min)

    def nearest(self, q_start, q_goal, problem) -> _CachedPlan | None:
        friction, mu_min = self._key(problem)
        best, best_distance = None, self.max_distance
        for plan in reversed(self.plans):
            if plan.friction != friction:
                continue
            distance = max(np.abs(plan.q_start - q_start).max(), np.abs(plan.q_goal - q_goal).max())
            distance += 2.0 * abs(math.log(mu_min / plan.mu_min))
            if distance <= best_distance:
                best, best_distance = plan, distance
        return best

    def add(self, q_start, q_goal, problem, t_step: float, u: np.ndarray) -> None:
        friction, mu_min = self._key(problem)
        self.plans.append(_CachedPlan(q_start.copy(), q_goal.copy(), friction, mu_min, t_step, u.copy()))
        del self.plans[: -self.size]

    def clear(self) -> None:
        self.plans.clear()


BASELINE_OPTIONS = FastOptions(qp_max_iter=1000, project_initial_guess=False, safe_upper_bracket=False,
                               cached_point_maps=False, lean_friction_rows=False,
                               fast_verification=False, split_rows=False)


@dataclasses.dataclass
class TransportProblem:
    """A transport from q_start (at rest) to q_goal (at rest) with objects on the tray.

    friction None means no friction constraint ('none').
    """

    q_start: np.ndarray
    q_goal: np.ndarray
    objects: list[TransportedObject]
    friction: FrictionModel | None = dataclasses.field(default_factory=FrictionModel.coulomb)
    duration: float = 0.0  # s; > 0 plans exactly this duration instead of the fastest
    max_planning_time: float = 0.0  # s; 0: the settings' max_planning_time, which also caps it


@dataclasses.dataclass
class PlanResult:
    success: bool
    message: str
    t_step: float = math.nan
    positions: np.ndarray | None = None  # (H+1, 6) rad
    velocities: np.ndarray | None = None  # (H+1, 6) rad/s
    accelerations: np.ndarray | None = None  # (H+1, 6) rad/s^2
    planning_time: float = 0.0  # s
    sqp_iterations: int = 0
    qp_solves: int = 0
    search_steps: int = 0  # t_step values tried with the SQP
    min_friction_margin: float = math.inf  # m/s^2 over the 500 Hz samples (inf: no objects)
    min_normal_acceleration: float = math.inf  # m/s^2 over the 500 Hz samples
    # True when the t_step search closed its bracket: no feasible trajectory is more than
    # horizon * t_step_tolerance shorter. False for a requested duration, and when the time
    # limit ended the search first (the trajectory is feasible and verified all the same).
    time_optimal: bool = False
    # s: no trajectory of this duration or shorter was found feasible (the joint-limit bound,
    # or the longest t_step the SQP found infeasible, times H); the optimum lies between it
    # and `duration`.
    duration_infeasible_below: float = 0.0

    @property
    def duration(self) -> float:
        return self.t_step * (len(self.positions) - 1) if self.positions is not None else math.nan

    def trajectory(self, joint_names) -> JointTrajectoryData:
        """Points 1..H (the controller interpolates from the start state at rest to point 1)."""
        times = self.t_step * np.arange(1, len(self.positions))
        return JointTrajectoryData(
            tuple(joint_names), times, self.positions[1:], self.velocities[1:], self.accelerations[1:]
        )


def _per_joint(matrix: np.ndarray, n: int) -> np.ndarray:
    """kron(matrix, I_n): the same map for each of n joints, the joint index running fastest."""
    matrix = np.atleast_2d(matrix)
    rows, columns = matrix.shape
    blocks = np.zeros((rows, n, columns, n))
    joints = np.arange(n)
    blocks[:, joints, :, joints] = matrix
    return blocks.reshape(rows * n, columns * n)


@functools.lru_cache(maxsize=4)
def _unit_step_maps(horizon: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(acc, vel, pos) waypoint maps of `_Grid` for t_step = 1 s (read-only, shared)."""
    k = horizon - 1
    acc = np.zeros((horizon + 1, k))
    acc[1:horizon] = np.eye(k)
    vel = np.zeros((horizon + 1, k))
    pos = np.zeros((horizon + 1, k))
    for i in range(horizon):
        vel[i + 1] = vel[i] + (acc[i] + acc[i + 1]) / 2
        pos[i + 1] = pos[i] + vel[i] + acc[i] / 3 + acc[i + 1] / 6
    for array in (acc, vel, pos):
        array.flags.writeable = False
    return acc, vel, pos


class _Grid:
    """Affine maps from u (K = H-1 free accelerations of one joint) to states at times s * t.

    For points s (in steps), q(s) = q0 + Eq[s] @ U, qd = Ev @ U, qdd = Ea @ U, with U (K, 6).
    The maps scale with the step: accelerations as t^0, velocities t, positions t^2, jerks 1/t.
    """

    def __init__(self, horizon: int, t_step: float):
        self.horizon, self.t = horizon, t_step
        self.acc, unit_vel, unit_pos = _unit_step_maps(horizon)
        self.vel, self.pos = t_step * unit_vel, t_step**2 * unit_pos
        self.jerk = (self.acc[1:] - self.acc[:-1]) / t_step

    def at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(Eq, Ev, Ea) rows for points s (in steps, 0 <= s <= H)."""
        s = np.asarray(s, dtype=float)
        i = np.minimum(np.floor(s).astype(int), self.horizon - 1)
        tau = ((s - i) * self.t)[:, None]
        a0, a1, v0, q0 = self.acc[i], self.acc[i + 1], self.vel[i], self.pos[i]
        slope = (a1 - a0) / self.t
        eq = q0 + tau * v0 + tau**2 / 2 * a0 + tau**3 / 6 * slope
        ev = v0 + tau * a0 + tau**2 / 2 * slope
        ea = a0 + tau * slope
        return eq, ev, ea


@dataclasses.dataclass
class _Outcome:
    feasible: bool
    u: np.ndarray | None
    reason: str
    iterations: int
    qp_solves: int
    min_margin: float = math.inf
    min_normal: float = math.inf


@dataclasses.dataclass(frozen=True)
class _UnitStep:
    """The SQP's matrices in the scaled accelerations w at t_step = 1 s, from which every t_step's follow.

    Jerk rows go as 1/t, waypoint positions as t^2 and velocities as t, so at t_step t the
    jerk Hessian is hessian_jerk / t^2 and the position Gram matrix position_gram * t^4. The
    goal and rest rows are E(t) = diag(t^2 I, t I) E_1: every E(t) has the null space of
    E_1, spanned by the orthonormal columns of null_basis (E_1' = goal_q goal_r).
    """

    goal_rows: np.ndarray  # E_1 (2n, K n): final positions, then final velocities
    goal_q: np.ndarray
    goal_r: np.ndarray
    null_basis: np.ndarray  # Z (K n, K n - 2n)
    jerk_rows: np.ndarray  # (H n, K n), jerk in rad/s^3 per unit w
    hessian_jerk: np.ndarray  # of sum((jerk / j_max)^2)
    position_gram: np.ndarray  # P' P, P the waypoint positions 1..H-1 per unit w
    reduced_hessian_jerk: np.ndarray  # Z' hessian_jerk Z
    reduced_position_gram: np.ndarray  # Z' P' P Z

    @classmethod
    def build(cls, horizon: int, n: int, acceleration_limit: float, jerk_limit: float) -> _UnitStep:
        grid = _Grid(horizon, 1.0)
        scale = np.tile(acceleration_limit * np.ones(n), horizon - 1)
        goal_rows = np.vstack([_per_joint(grid.pos[horizon], n), _per_joint(grid.vel[horizon], n)]) * scale
        q_factor, r_factor = np.linalg.qr(goal_rows.T, mode="complete")
        basis = q_factor[:, 2 * n :]
        jerk_rows = _per_joint(grid.jerk, n) * scale
        hessian_jerk = 2.0 * jerk_rows.T @ jerk_rows / jerk_limit**2
        positions = _per_joint(grid.pos[1:horizon], n) * scale
        reduced_positions = positions @ basis
        return cls(
            goal_rows, q_factor[:, : 2 * n], r_factor[: 2 * n], basis, jerk_rows, hessian_jerk, positions.T @ positions,
            basis.T @ hessian_jerk @ basis, reduced_positions.T @ reduced_positions,
        )


class TransportPlanner:
    def __init__(self, robot: TrayRobot | None = None, settings: PlannerSettings | None = None,
                 options: FastOptions | None = None):
        self.robot = robot or TrayRobot()
        self.settings = settings or PlannerSettings()
        self.options = options or FastOptions()
        self._point_map_cache: dict[bytes, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self.cache = SolutionCache() if self.options.solution_cache else None
        self.n_joints = len(self.robot.joint_names)
        self._multipliers = None  # inequality multipliers of the last QP solved
        self._unit_step_cache = None
        self._unit_step()  # built here, not in the first plan's time (100+ ms on a loaded machine)

    # Public API ----------------------------------------------------------------------------
    def plan(self, problem: TransportProblem) -> PlanResult:
        """The fastest (or the requested-duration) trajectory; never raises for infeasibility.

        The time limit (problem.max_planning_time, capped by settings.max_planning_time) is
        checked before every QP, linearisation and 500 Hz check, so a plan overruns it by at
        most one of those. When it ends the search, the fastest verified trajectory found so
        far is returned with success, time_optimal False and the bracket the optimum lies in;
        a plan fails on time only when nothing feasible was found.
        """
        settings = self.settings
        clock_start = time.perf_counter()
        requested_limit = problem.max_planning_time
        if not (math.isfinite(requested_limit) and requested_limit >= 0.0):
            return PlanResult(
                False, f"max_planning_time must be >= 0 s (0: the planner's default), got {requested_limit}"
            )
        time_limit = settings.max_planning_time
        if requested_limit > 0:
            time_limit = min(requested_limit, time_limit)
        deadline = clock_start + time_limit
        q_start = np.asarray(problem.q_start, dtype=float)
        q_goal = np.asarray(problem.q_goal, dtype=float)
        for name, q in (("start", q_start), ("goal", q_goal)):
            if q.shape != (self.n_joints,) or not np.all(np.isfinite(q)):
                return PlanResult(False, f"{name} configuration must be {self.n_joints} finite joint angles")
            if np.any(q < self.robot.lower) or np.any(q > self.robot.upper):
                return PlanResult(False, f"{name} configuration is outside the joint limits")
        extra_points: list[float] = []
        self._multipliers = None
        totals = {"iterations": 0, "qp_solves": 0, "steps": 0}
        horizon = settings.horizon

        def attempt(t_step: float, warm: np.ndarray | None, initial: bool = False) -> _Outcome:
            if time.perf_counter() > deadline:
                return _Outcome(False, None, _TIME_LIMIT, 0, 0)
            sqp = _FixedStepSQP(self, problem, q_start, q_goal, t_step, extra_points)
            if initial and self.options.project_initial_guess:
                warm = sqp.project(warm)
            outcome = sqp.run(warm, deadline)
            totals["iterations"] += outcome.iterations
            totals["qp_solves"] += outcome.qp_solves
            totals["steps"] += 1
            return outcome

        def result(success: bool, message: str, t_step=math.nan, outcome: _Outcome | None = None,
                   time_optimal: bool = False, infeasible_below: float = 0.0) -> PlanResult:
            plan = PlanResult(
                success,
                message,
                planning_time=time.perf_counter() - clock_start,
                sqp_iterations=totals["iterations"],
                qp_solves=totals["qp_solves"],
                search_steps=totals["steps"],
                time_optimal=time_optimal,
                duration_infeasible_below=infeasible_below,
            )
            if outcome is not None and outcome.u is not None:
                plan.t_step = t_step
                plan.positions, plan.velocities, plan.accelerations = self.states(q_start, outcome.u, t_step)
                # The QP meets the goal to ~1e-9; the controller wants an exact stop at the end.
                plan.positions[-1], plan.velocities[-1], plan.accelerations[-1] = q_goal, 0.0, 0.0
                plan.min_friction_margin, plan.min_normal_acceleration = outcome.min_margin, outcome.min_normal
            return plan

        if problem.duration < 0 or not math.isfinite(problem.duration):
            return result(False, f"duration must be >= 0 s (0: time-optimal), got {problem.duration}")
        bound = self.joint_limit_bound(q_start, q_goal)  # s, no trajectory is shorter
        target = problem.duration / horizon  # 0: time-optimal
        if target > 0:
            if problem.duration < bound:
                return result(
                    False,
                    f"no trajectory of {problem.duration:.4f} s satisfies the constraints: the joint limits need at "
                    f"least {bound:.4f} s (the slowest joint's time-optimal rest-to-rest move)",
                    infeasible_below=bound,
                )
            # The requested duration straight from the initial guess; near the fastest possible
            # duration that SQP may not find a feasible point, and the search below shrinks to
            # it from a feasible longer trajectory instead (the paper: "stop shrinking there").
            outcome = attempt(target, self._initial_guess(q_start, q_goal, target), initial=True)
            if outcome.feasible or target >= settings.initial_t_step or outcome.reason == _TIME_LIMIT:
                return self._requested(result, problem.duration, target, outcome, time_limit, bound)

        high = settings.initial_t_step
        best = None
        low = target
        bound_step = bound / horizon
        cached = None
        if self.cache is not None and target == 0:
            cached = self.cache.nearest(q_start, q_goal, problem)
        if cached is not None:
            bracket = self._cached_bracket(attempt, cached, bound_step)
            if bracket is _TIME_LIMIT:
                return result(False, f"{_TIME_LIMIT} ({time_limit:g} s) before any feasible trajectory was found")
            best, high, low = bracket
        if best is None and self.options.safe_upper_bracket:
            safe = self._safe_upper_t_step(problem, q_start, q_goal, bound / horizon, extra_points, deadline)
            if safe is not None:
                best = attempt(safe, self._initial_guess(q_start, q_goal, safe), initial=True)
                if best.feasible:
                    high = safe
                elif best.reason == _TIME_LIMIT:
                    return result(False, f"{_TIME_LIMIT} ({time_limit:g} s) before any feasible trajectory was found")
        if best is None or not best.feasible:
            best = attempt(high, self._initial_guess(q_start, q_goal, high), initial=True)
        if not best.feasible:
            if best.reason == _TIME_LIMIT:
                return result(False, f"{_TIME_LIMIT} ({time_limit:g} s) before any feasible trajectory was found")
            return result(False, f"no feasible trajectory even at t_step = {high} s: {best.reason}")
        best_t = high
        timed_out = False
        while high - low >= settings.t_step_tolerance:
            mid = 0.5 * (low + high)
            if mid < bound_step:  # provably infeasible: no SQP needed
                low = mid
                continue
            outcome = attempt(mid, best.u * (best_t / mid) ** 2)
            if outcome.reason == _TIME_LIMIT:
                timed_out = True
                break
            if outcome.feasible:
                best, best_t, high = outcome, mid, mid
            else:
                low = mid
        infeasible_below = max(low * horizon, bound)
        if timed_out:
            if target > 0:
                return result(
                    False,
                    f"{_TIME_LIMIT} ({time_limit:g} s) before a trajectory of the requested {problem.duration:.4f} s "
                    f"was found; the fastest feasible one found takes {best_t * horizon:.4f} s",
                    infeasible_below=bound,  # the search stopped above the request: only the bound is known
                )
            return result(
                True,
                f"not proven time-optimal: {_TIME_LIMIT} ({time_limit:g} s) before the search converged; the "
                f"fastest lies in [{infeasible_below:.4f}, {best_t * horizon:.4f}] s",
                best_t, best, time_optimal=False, infeasible_below=infeasible_below,
            )
        if target > 0:  # the requested duration itself, from the feasible trajectory just above it
            outcome = attempt(target, best.u * (best_t / target) ** 2)
            return self._requested(result, problem.duration, target, outcome, time_limit, bound)
        polished = _FixedStepSQP(self, problem, q_start, q_goal, best_t, extra_points).polish(best.u, deadline)
        if polished is not None:
            best = dataclasses.replace(best, u=polished[0], min_margin=polished[1], min_normal=polished[2])
        if self.cache is not None:
            self.cache.add(q_start, q_goal, problem, best_t, best.u)
        return result(
            True, f"time-optimal within {settings.t_step_tolerance * 1e6:.0f} us per step", best_t, best,
            time_optimal=True, infeasible_below=infeasible_below,
        )

    @staticmethod
    def _requested(
        result, duration: float, t_step: float, outcome: _Outcome, time_limit: float, bound: float
    ) -> PlanResult:
        if outcome.feasible:
            return result(True, f"planned the requested {duration:.4f} s", t_step, outcome, infeasible_below=bound)
        if outcome.reason == _TIME_LIMIT:
            message = f"{_TIME_LIMIT} ({time_limit:g} s) before a trajectory of {duration:.4f} s was found"
        else:
            message = f"no trajectory of {duration:.4f} s satisfies the constraints: {outcome.reason}"
        return result(False, message, infeasible_below=bound)

    def states(self, q_start: np.ndarray, u: np.ndarray, t_step: float):
        """(q, qd, qdd) at the H+1 waypoints for the free accelerations u (K, 6)."""
        grid = _Grid(self.settings.horizon, t_step)
        return q_start + grid.pos @ u, grid.vel @ u, grid.acc @ u

    def sample(self, q_start: np.ndarray, u: np.ndarray, t_step: float, rate: float):
        """The executed motion (q, qd, qdd) at `rate` Hz from 0 to the end, and the sample times."""
        duration = t_step * self.settings.horizon
        times = np.append(np.arange(0.0, duration, 1.0 / rate), duration)
        grid = _Grid(self.settings.horizon, t_step)
        if self.options.fast_verification:
            # The piecewise cubic from the waypoint states: the same motion as grid.at(...) @ u.
            positions, velocities, accelerations = q_start + grid.pos @ u, grid.vel @ u, grid.acc @ u
            steps = times / t_step
            index = np.minimum(np.floor(steps).astype(int), self.settings.horizon - 1)
            tau = ((steps - index) * t_step)[:, None]
            a0 = accelerations[index]
            jerk = (accelerations[index + 1] - a0) / t_step
            v0 = velocities[index]
            q = positions[index] + tau * (v0 + tau * (a0 / 2 + tau * jerk / 6))
            return times, q, v0 + tau * (a0 + tau * jerk / 2), a0 + tau * jerk
        eq, ev, ea = grid.at(times / t_step)
        return times, q_start + eq @ u, ev @ u, ea @ u

    def joint_limit_bound(self, q_start: np.ndarray, q_goal: np.ndarray) -> float:
        """A lower bound on the duration (s): the slowest joint's rest-to-rest time-optimal move.

        Ruckig under the acceleration and jerk limits, and 1.05 times the velocity limit (our
        velocity rows hold at constraint points and 500 Hz samples, not in between).
        """
        n = self.n_joints
        otg, trajectory, params = ruckig.Ruckig(n), ruckig.Trajectory(n), ruckig.InputParameter(n)
        params.current_position, params.target_position = q_start.tolist(), q_goal.tolist()
        params.max_velocity = (1.05 * self.settings.velocity_scale * self.robot.velocity_limit).tolist()
        params.max_acceleration = [self.settings.acceleration_limit] * n
        params.max_jerk = [self.settings.jerk_limit] * n
        params.synchronization = ruckig.Synchronization.No
        if otg.calculate(params, trajectory) not in (ruckig.Result.Working, ruckig.Result.Finished):
            return 0.0
        return float(max(trajectory.independent_min_durations))

    def _cached_bracket(self, attempt, cached: "_CachedPlan", bound_step: float):
        """(best feasible outcome or None, its t_step, the longest t_step found infeasible) around a similar
        earlier plan's t_step: up from t_c (1 + d) until feasible, then down from t_c (1 - d) until infeasible,
        the step doubling each time. _TIME_LIMIT if the deadline passed."""
        settings, delta = self.settings, self.options.cache_bracket
        low, best, high = 0.0, None, settings.initial_t_step
        step = delta
        while True:  # upwards: the first feasible t_step
            t_step = cached.t_step * (1.0 + step)
            if t_step >= settings.initial_t_step:
                return None, settings.initial_t_step, low
            outcome = attempt(t_step, cached.u * (cached.t_step / t_step) ** 2, initial=True)
            if outcome.reason == _TIME_LIMIT:
                return _TIME_LIMIT
            if outcome.feasible:
                best, high = outcome, t_step
                break
            low = t_step
            step *= 2.0
        if low > 0.0:
            return best, high, low
        step = delta
        while True:  # downwards: the first infeasible t_step
            t_step = cached.t_step * (1.0 - step)
            if t_step <= bound_step or step >= 0.5:
                return best, high, 0.0
            outcome = attempt(t_step, best.u * (high / t_step) ** 2)
            if outcome.reason == _TIME_LIMIT:
                return best, high, 0.0  # the bisection below ends at once and returns best (anytime)
            if not outcome.feasible:
                return best, high, t_step
            best, high = outcome, t_step
            step *= 2.0

    def _safe_upper_t_step(self, problem, q_start, q_goal, bound_step, extra_points, deadline) -> float | None:
        """The shortest t_step of a geometric scan up from the joint-limit bound at which the projected
        minimum-jerk guess meets every constraint at the constraint points; None if none up to initial_t_step."""
        settings, factor = self.settings, self.options.safe_scan_factor
        t_step = max(bound_step, 1e-3)
        while t_step < settings.initial_t_step:
            if time.perf_counter() > deadline:
                return None
            sqp = _FixedStepSQP(self, problem, q_start, q_goal, t_step, extra_points)
            if sqp.guess_is_feasible(sqp.project(self._initial_guess(q_start, q_goal, t_step))):
                return t_step
            t_step *= factor
        return None

    def _unit_point_maps(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(Eq, Ev, Ea) of `_Grid.at` at t_step = 1 s for these points (read-only, cached per point set)."""
        key = points.tobytes()
        maps = self._point_map_cache.get(key)
        if maps is None:
            if len(self._point_map_cache) > 64:
                self._point_map_cache.clear()
            maps = _Grid(self.settings.horizon, 1.0).at(points)
            for array in maps:
                array.flags.writeable = False
            self._point_map_cache[key] = maps
        return maps

    def _unit_step(self) -> _UnitStep:
        """The t_step-independent matrices of the SQP, cached per horizon and limits."""
        settings, n = self.settings, self.n_joints
        key = (settings.horizon, settings.acceleration_limit, settings.jerk_limit, n)
        if self._unit_step_cache is None or self._unit_step_cache[0] != key:
            self._unit_step_cache = (key, _UnitStep.build(settings.horizon, n, settings.acceleration_limit, settings.jerk_limit))
        return self._unit_step_cache[1]

    # One SQP at a fixed t_step ---------------------------------------------------------------
    def _initial_guess(self, q_start, q_goal, t_step) -> np.ndarray:
        """Accelerations of a minimum-jerk joint move over the horizon at the waypoints."""
        horizon = self.settings.horizon
        tau = np.arange(1, horizon) / horizon
        duration = horizon * t_step
        dds = (60 * tau - 180 * tau**2 + 120 * tau**3) / duration**2
        return dds[:, None] * (q_goal - q_start)[None, :]

    def _verify(self, problem, q_start, u, t_step, v_max, lower, upper):
        """Check the executed motion at the controller rate.

        Returns (ok, min friction margin, min normal acceleration, points to add in steps).
        """
        times, q, qd, qdd = self.sample(q_start, u, t_step, self.settings.check_rate)
        bad = np.any(np.abs(qd) > v_max + 1e-9, axis=1) | np.any((q < lower) | (q > upper), axis=1)
        margin_min, normal_min = math.inf, math.inf
        margins = None
        if len(problem.objects):
            # With 'none' the Coulomb margin is still reported (it says how far the motion slips).
            centroids = np.array([o.centroid for o in problem.objects], dtype=float)
            mu_s = np.array([o.mu_s for o in problem.objects], dtype=float)
            if self.options.fast_verification and batched_kinematics.supported(self.robot):
                kin = batched_kinematics.batched_values(self.robot, q, qd, qdd, centroids)
                s, tangential_sq, mu, _ = contact_terms(kin, mu_s, problem.friction)
                margins, normals = mu * s - np.sqrt(tangential_sq), s
            else:
                margins, normals = friction_margin(self.robot, q, qd, qdd, centroids, mu_s, problem.friction)
            margin_min, normal_min = float(margins.min()), float(normals.min())
            if problem.friction is not None:
                bad |= np.any(margins < 0.0, axis=1) | np.any(normals < self.settings.lift_off_epsilon, axis=1)
        if not np.any(bad):
            return True, margin_min, normal_min, np.empty(0)
        # Add the worst sample of every run of consecutive violating samples.
        index = np.flatnonzero(bad)
        runs = np.split(index, np.flatnonzero(np.diff(index) > 1) + 1)
        score = margins.min(axis=1) if margins is not None else np.zeros(len(times))
        worst = [run[np.argmin(score[run])] for run in runs]
        return False, margin_min, normal_min, times[worst] / t_step


class _SplitRows:
    """The QP rows as two blocks, the linear ones (kept per point set) and the nonlinear ones (per
    linearisation), standing for their vertical stack in `rows @ x` and `rows[mask]`."""

    def __init__(self, linear: np.ndarray, nonlinear: np.ndarray):
        self.linear, self.nonlinear = linear, nonlinear
        self.n_linear = len(linear)

    def __matmul__(self, x: np.ndarray) -> np.ndarray:
        return np.concatenate([self.linear @ x, self.nonlinear @ x])

    def __getitem__(self, mask: np.ndarray) -> np.ndarray:
        return np.vstack([self.linear[mask[: self.n_linear]], self.nonlinear[mask[self.n_linear :]]])


class _FixedStepSQP:
    """The SQP at one t_step: linearise, solve one warm-started QP, accept or shrink the step.

    Variables are scaled, w = u / a_max (each in [-1, 1]), plus the shared slack sigma; the
    QPs see (y, sigma) with w = w_goal + Z y.
    Constraint points are the waypoints 1..H-1, `interior_points` per step, and the points
    the 500 Hz check added (the end points are fixed states at rest).

    Each QP holds only a working set of its rows: those within `working_band` of their
    bounds, those with a nonzero multiplier in the last solve, and any that the last QP
    solution violated (found by checking every row, then re-solving). The QP is convex, so
    the working-set solution that satisfies every row is the full QP's solution. ProxSuite's
    warm start needs the multipliers of every inequality; box constraints cannot be warm
    started in proxsuite 0.8, so the acceleration limits are ordinary rows.
    """

    def __init__(self, planner: TransportPlanner, problem, q_start, q_goal, t_step, extra_points):
        self.planner, self.problem, self.settings = planner, problem, planner.settings
        self.robot = planner.robot
        settings = self.settings
        self.n, self.horizon = planner.n_joints, settings.horizon
        self.k = self.horizon - 1
        self.n_u = self.k * self.n
        self.q_start, self.q_goal, self.t = q_start, q_goal, t_step
        self.grid = _Grid(self.horizon, t_step)
        n = self.n
        self.a_max = settings.acceleration_limit * np.ones(n)
        self.j_max = settings.jerk_limit * np.ones(n)
        self.v_max = settings.velocity_scale * self.robot.velocity_limit * (1 - 1e-3)
        self.lower, self.upper = self.robot.lower + 1e-3, self.robot.upper - 1e-3
        self.scale = np.tile(self.a_max, self.k)  # u = scale * w

        unit = planner._unit_step()
        self.jerk_rows = unit.jerk_rows / t_step  # (H n, K n) in w
        self.hessian_jerk = unit.hessian_jerk / t_step**2
        # Proximal metric: step length in scaled accelerations plus, weighted, in joint positions
        # at the waypoints; position changes tilt the tray, and that is where the
        # linearisation of the friction cone fails first.
        kappa = settings.position_proximal_weight * t_step**4
        self.proximal_metric = np.eye(self.n_u) + kappa * unit.position_gram
        self.equality = np.zeros((2 * n, self.n_u + 1))  # goal and rest rows
        self.equality[:, : self.n_u] = unit.goal_rows * np.repeat([t_step**2, t_step], n)[:, None]
        self.equality_rhs = np.concatenate([q_goal - q_start, np.zeros(n)])
        # The QPs run in the null space of those rows: w = w_goal + Z y meets them exactly for
        # every y, so each QP has 2n fewer variables, no equality rows, and the goal holds to
        # rounding whatever the QP's tolerance.
        self.null_basis = unit.null_basis
        self.w_goal = unit.goal_q @ np.linalg.solve(unit.goal_r.T, self.equality_rhs / np.repeat([t_step**2, t_step], n))
        self.reduced_jerk = unit.reduced_hessian_jerk / t_step**2
        self.reduced_proximal = np.eye(unit.null_basis.shape[1]) + kappa * unit.reduced_position_gram

        self.objects = problem.objects if problem.friction is not None else []
        self.centroids = np.array([o.centroid for o in self.objects], dtype=float).reshape(-1, 3)
        self.mu_s = np.array([o.mu_s for o in self.objects], dtype=float)
        interior = np.arange(1, settings.interior_points + 1) / (settings.interior_points + 1)
        self.base_points = np.concatenate(
            [np.arange(1.0, self.horizon), (np.arange(self.horizon)[:, None] + interior).ravel()]
        )
        self.extra_points = extra_points
        self.jerk_weight = settings.search_jerk_weight
        self.deadline = math.inf  # perf_counter() time; run() and polish() set it
        self._set_points()

    def _set_points(self) -> None:
        """Constraint points (in steps) and the linear rows that depend on them."""
        points = np.unique(np.concatenate([self.base_points, self.extra_points]))
        self.points = points[(points > 0.0) & (points < self.horizon)]
        count = len(self.points)
        if self.planner.options.cached_point_maps:
            unit_q, unit_v, unit_a = self.planner._unit_point_maps(self.points)
            self.eq_map, self.ev_map, self.ea_map = self.t**2 * unit_q, self.t * unit_v, unit_a
        else:
            self.eq_map, self.ev_map, self.ea_map = self.grid.at(self.points)
        # Linear rows in w, with bounds and the unit their slack is measured in:
        # jerk, velocity, position (relative to q_start) and acceleration limits.
        self.state_maps = np.stack([self.eq_map, self.ev_map, self.ea_map], axis=2)  # (P, K, 3)
        n, n_u, n_jerk = self.n, self.n_u, len(self.jerk_rows)
        self.linear_matrix = np.zeros((n_jerk + 2 * count * n + n_u, n_u + 1))  # the slack column is 0
        self.linear_matrix[:n_jerk, :n_u] = self.jerk_rows
        for block, state_map in enumerate((self.ev_map, self.eq_map)):
            start = n_jerk + block * count * n
            rows = self.linear_matrix[start : start + count * n, :n_u].reshape(count, n, self.k, n)
            rows[:, np.arange(n), :, np.arange(n)] = state_map * self.a_max[:, None, None]  # = _per_joint(map) * scale
        self.linear_matrix[-n_u:, :n_u] = np.eye(n_u)
        self.linear_low = np.concatenate(
            [
                np.tile(-self.j_max, self.horizon),
                np.tile(-self.v_max, count),
                np.tile(self.lower - self.q_start, count),
                -np.ones(self.n_u),
            ]
        )
        self.linear_high = np.concatenate(
            [
                np.tile(self.j_max, self.horizon),
                np.tile(self.v_max, count),
                np.tile(self.upper - self.q_start, count),
                np.ones(self.n_u),
            ]
        )
        self.linear_unit = np.concatenate(
            [
                np.tile(self.j_max, self.horizon),
                np.tile(self.v_max, count),
                np.full(count * self.n, 1.0),
                np.ones(self.n_u),
            ]
        )
        self.duals = None  # multipliers of every row, kept between QPs of this point set

    # Evaluation -------------------------------------------------------------------------------
    def _states(self, u):
        return self.q_start + self.eq_map @ u, self.ev_map @ u, self.ea_map @ u

    def _values(self, u):
        """(cone h, normal s) at the points, each (P, m); None without objects."""
        if not self.objects:
            return None
        if self.planner.options.lean_friction_rows:
            return friction_rows.values(self.robot, *self._states(u), self.centroids, self.mu_s, self.problem.friction)
        kin = inertial_kinematics(self.robot, *self._states(u), self.centroids, derivatives=False)
        s, tangential_sq, mu, _ = contact_terms(kin, self.mu_s, self.problem.friction)
        return cone_function(s, tangential_sq, mu), s

    def _violation(self, values) -> float:
        if values is None:
            return 0.0
        cone, normal = values
        return float(max(0.0, -cone.min(), (self.settings.lift_off_epsilon - normal).max()))

    def _jerk_cost(self, u) -> float:
        return float(np.sum(((self.grid.jerk @ u) / self.j_max) ** 2))

    def _merit(self, u, values) -> float:
        return self.jerk_weight * self._jerk_cost(u) + self.settings.penalty * self._violation(values)

    def _meets_joint_rows(self, u) -> bool:
        """Whether u meets the goal, rest and every joint limit row to the QP's tolerance."""
        w = np.append(u.ravel() / self.scale, 0.0)
        tolerance = self.settings.qp_eps_abs
        activity = self.linear_matrix @ w
        return bool(
            np.all(np.abs(self.equality @ w - self.equality_rhs) <= tolerance)
            and np.all(activity >= self.linear_low - tolerance)
            and np.all(activity <= self.linear_high + tolerance)
        )

    def _rows(self, u):
        """All inequality rows in (w, sigma), their bounds and slack units, linearised at u.

        The last row is sigma >= 0; every nonlinear row carries +sigma.
        """
        settings = self.settings
        n_linear = len(self.linear_low)
        kinds = []
        if self.objects and self.planner.options.lean_friction_rows:
            cone, normal, d_cone, d_normal = friction_rows.rows(
                self.robot, *self._states(u), self.centroids, self.mu_s, self.problem.friction
            )
            kinds = [(cone, d_cone, settings.friction_buffer), (normal, d_normal, settings.lift_off_epsilon)]
        elif self.objects:
            kin = inertial_kinematics(self.robot, *self._states(u), self.centroids)
            cons = friction_constraints(kin, self.mu_s, self.problem.friction)
            kinds = [
                (cons.cone, np.stack([cons.cone_dq, cons.cone_dqd, cons.cone_dqdd], axis=2), settings.friction_buffer),
                (
                    cons.normal_acceleration,
                    np.stack([cons.normal_dq, cons.normal_dqd, cons.normal_dqdd], axis=2),
                    settings.lift_off_epsilon,
                ),
            ]
        n_per_kind = kinds[0][0].size if kinds else 0
        n_rows = n_linear + 2 * n_per_kind + 1
        split = self.planner.options.split_rows
        if split:
            # The linear rows are not copied: the matrix holds the nonlinear rows and sigma >= 0.
            nonlinear = np.zeros((n_rows - n_linear, self.n_u + 1))
            nonlinear[:, self.n_u] = 1.0
            matrix, first = nonlinear, 0
        else:
            matrix = np.zeros((n_rows, self.n_u + 1))
            matrix[:n_linear] = self.linear_matrix
            matrix[n_linear:, self.n_u] = 1.0  # the shared slack relaxes every nonlinear row
            first = n_linear
        low = np.empty(n_rows)
        low[:n_linear] = self.linear_low
        low[-1] = 0.0
        for kind, (value, derivative, target) in enumerate(kinds):
            start = n_linear + kind * n_per_kind
            row = first + kind * n_per_kind
            # Chain rule through the affine state maps: (P, 1, K, 3) @ (P, m, 3, 6) -> (P, m, K, 6).
            jacobian = (self.state_maps[:, None] @ derivative).reshape(-1, self.n_u)
            matrix[row : row + n_per_kind, : self.n_u] = jacobian * self.scale
            low[start : start + n_per_kind] = target - value.ravel() + jacobian @ u.ravel()
        high = low + _ONE_SIDED
        high[:n_linear] = self.linear_high
        unit = np.full(n_rows, settings.friction_band_unit)
        unit[:n_linear] = self.linear_unit
        unit[-1] = 1.0
        if split:
            matrix = _SplitRows(self.linear_matrix, matrix)
        return matrix, low, high, unit

    # The QP on a working set of rows -----------------------------------------------------------
    def _solve_qp(self, u, values, proximal, rows, low, high, unit):
        """Solve the linearised QP on a working set of rows; returns (status, w, sigma, qp solves).

        ProxSuite sees (y, sigma) with w = w_goal + Z y; rows, bounds and the returned w are in
        (w, sigma), as `_rows` builds them.
        """
        n_u, basis = self.n_u, self.null_basis
        n_reduced = basis.shape[1]
        w = u.ravel() / self.scale
        hessian = np.zeros((n_reduced + 1, n_reduced + 1))
        hessian[:n_reduced, :n_reduced] = self.jerk_weight * self.reduced_jerk + proximal * self.reduced_proximal
        hessian[n_reduced, n_reduced] = 1e-6
        gradient = np.zeros(n_reduced + 1)
        gradient[:n_reduced] = basis.T @ (
            self.jerk_weight * (self.hessian_jerk @ self.w_goal) + proximal * (self.proximal_metric @ (self.w_goal - w))
        )
        gradient[n_reduced] = self.settings.penalty if self.objects else 0.0
        if self.duals is None or len(self.duals[1]) != len(low):
            inherited = self.planner._multipliers
            cold = inherited is None or len(inherited) != len(low)
            # Multipliers of the last t_step's QP, where the rows are the same constraints.
            self.duals = (np.append(w, self._violation(values)), np.zeros(len(low)) if cold else inherited)
        else:
            cold = False
        x_guess, z_full = self.duals
        activity = rows @ x_guess
        slack = np.minimum(activity - low, high - activity) / unit
        working = (slack < self.settings.working_band) | (z_full != 0.0)
        working[-1] = True  # sigma >= 0
        # What w_goal contributes to each row (split rows: to the selected rows only).
        offset = None if isinstance(rows, _SplitRows) else rows[:, :n_u] @ self.w_goal
        solves = 0
        for _ in range(6):
            if time.perf_counter() > self.deadline:
                self.duals = None
                return _TIMED_OUT, None, None, solves
            selected = rows[working]
            reduced_rows = np.empty((len(selected), n_reduced + 1))
            reduced_rows[:, :n_reduced] = selected[:, :n_u] @ basis
            reduced_rows[:, n_reduced] = selected[:, n_u]
            qp = proxsuite.proxqp.dense.QP(n_reduced + 1, 0, int(working.sum()), False)
            qp.settings.eps_abs = self.settings.qp_eps_abs
            qp.settings.max_iter = self.planner.options.qp_max_iter
            qp.settings.preconditioner_max_iter = self.settings.qp_equilibration_iterations
            selected_offset = selected[:, :n_u] @ self.w_goal if offset is None else offset[working]
            qp.init(hessian, gradient, None, None, reduced_rows, low[working] - selected_offset,
                    high[working] - selected_offset)
            if cold:
                qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.NO_INITIAL_GUESS
                qp.solve()
            else:
                qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START
                qp.solve(np.append(basis.T @ (x_guess[:n_u] - self.w_goal), x_guess[n_u]), None, z_full[working])
            solves += 1
            status = qp.results.info.status
            if status != proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED:
                self.duals = None
                return status, None, None, solves
            x = np.append(self.w_goal + basis @ qp.results.x[:n_reduced], qp.results.x[n_reduced])
            activity = rows @ x
            violated = ((activity < low - 1e-6 * unit) | (activity > high + 1e-6 * unit)) & ~working
            z_full = np.zeros(len(low))
            z_full[working] = qp.results.z
            x_guess, cold = x, False
            if not np.any(violated):
                self.duals = (x_guess, z_full)
                self.planner._multipliers = z_full
                return status, x[:n_u], x[n_u], solves
            working |= violated
        self.duals = None
        return proxsuite.proxqp.QPSolverOutput.PROXQP_MAX_ITER_REACHED, None, None, solves

    def _out_of_time(self) -> bool:
        return time.perf_counter() > self.deadline

    def project(self, u: np.ndarray) -> np.ndarray:
        """u (K, 6) moved onto the goal and rest rows: the nearest point in the scaled accelerations w."""
        w = u.ravel() / self.scale
        w = self.w_goal + self.null_basis @ (self.null_basis.T @ (w - self.w_goal))
        return (w * self.scale).reshape(self.k, self.n)

    def guess_is_feasible(self, u: np.ndarray) -> bool:
        """Whether u meets every constraint at the constraint points (no 500 Hz check)."""
        return self._violation(self._values(u)) == 0.0 and self._meets_joint_rows(u)

    def run(self, warm, deadline) -> _Outcome:
        """The SQP from `warm` (K, 6) until feasible and verified at 500 Hz, judged infeasible, or `deadline`."""
        settings = self.settings
        self.deadline = deadline
        u = np.clip(np.asarray(warm, dtype=float).reshape(self.k, self.n), -self.a_max, self.a_max)
        values = self._values(u)
        if self._out_of_time():
            return _Outcome(False, None, _TIME_LIMIT, 0, 0)
        if self._violation(values) == 0.0 and self._meets_joint_rows(u):
            # Already feasible (typically the last solution, slowed down): no QP needed.
            ok, margin, normal, _ = self.planner._verify(
                self.problem, self.q_start, u, self.t, self.v_max, self.lower, self.upper
            )
            if ok:
                return _Outcome(True, u, "the warm start is feasible", 0, 0, margin, normal)
        proximal = settings.proximal_weight
        iterations = qp_solves = verification_rounds = 0
        history: list[float] = []
        slack_history: list[float] = []
        while iterations < settings.max_sqp_iterations:
            if self._out_of_time():
                return _Outcome(False, None, _TIME_LIMIT, iterations, qp_solves)
            iterations += 1
            rows, low, high, unit = self._rows(u)
            accepted = False
            for _ in range(3):
                status, w_new, sigma, solves = self._solve_qp(u, values, proximal, rows, low, high, unit)
                qp_solves += solves
                if status is _TIMED_OUT:
                    return _Outcome(False, None, _TIME_LIMIT, iterations, qp_solves)
                if status == proxsuite.proxqp.QPSolverOutput.PROXQP_PRIMAL_INFEASIBLE:
                    return _Outcome(False, None, "joint limits cannot reach the goal in this time", iterations, qp_solves)
                if w_new is None:
                    proximal *= 10.0
                    continue
                if sigma > settings.infeasible_slack_at_once * settings.friction_buffer:
                    return _Outcome(
                        False, None, f"the linearised friction constraints need a slack of {sigma:.3g} m/s^2",
                        iterations, qp_solves,
                    )
                # Backtracking along the QP step on the merit f + rho * violation. Every point
                # of the segment satisfies the (linear) joint-space constraints if u does.
                step = (w_new * self.scale).reshape(self.k, self.n) - u
                merit_now = self._merit(u, values)
                for fraction in settings.line_search_fractions:
                    u_try = u + fraction * step
                    values_try = self._values(u_try)
                    if self._merit(u_try, values_try) < merit_now - 1e-9 or (
                        fraction == 1.0 and self._violation(values_try) == 0.0
                    ):
                        u, values, accepted = u_try, values_try, True
                        break
                if accepted:
                    # The proximal weight acts as an inverse trust-region radius: after a
                    # shortened step the next QP is asked for a step about as long as this one.
                    factor = settings.proximal_shrink if fraction == 1.0 else settings.proximal_growth / fraction
                    proximal = max(settings.proximal_weight, proximal * factor)
                    break
                proximal *= 10.0
            if not accepted:
                return _Outcome(False, None, "no step lowers the constraint violation", iterations, qp_solves)

            current = self._violation(values)
            # A warm start may break the joint-space rows (accelerations clipped, jerk grown by
            # the rescaling); a fraction of the QP step then still breaks them a little.
            if current == 0.0 and self._meets_joint_rows(u):
                if self._out_of_time():
                    return _Outcome(False, None, _TIME_LIMIT, iterations, qp_solves)
                ok, margin, normal, worst = self.planner._verify(
                    self.problem, self.q_start, u, self.t, self.v_max, self.lower, self.upper
                )
                if ok:
                    return _Outcome(True, u, "feasible", iterations, qp_solves, margin, normal)
                verification_rounds += 1
                if verification_rounds > settings.max_verification_rounds:
                    return _Outcome(
                        False, None, "the 500 Hz check still fails after added constraint points", iterations, qp_solves
                    )
                self.extra_points.extend(worst.tolist())
                self._set_points()
                values = self._values(u)
                history.clear()
                slack_history.clear()
                continue
            history.append(current)
            if len(history) >= 5 and current > 0.9 * history[-5]:
                return _Outcome(False, None, f"constraint violation stalls at {current:.3g} m/s^2", iterations, qp_solves)
            # Even the linearised constraints cannot be met, iteration after iteration: the
            # slack the QP needs stays above the margin it was asked for.
            slack_history.append(sigma)
            if len(slack_history) >= settings.infeasible_slack_iterations and min(
                slack_history[-settings.infeasible_slack_iterations :]
            ) > settings.infeasible_slack_buffers * settings.friction_buffer:
                return _Outcome(
                    False, None, f"the linearised friction constraints need a slack of {sigma:.3g} m/s^2", iterations, qp_solves
                )
        return _Outcome(
            False, None, f"no feasible point in {settings.max_sqp_iterations} SQP iterations", iterations, qp_solves
        )

    def polish(self, u, deadline) -> tuple[np.ndarray, float, float] | None:
        """Lower the jerk of a feasible u at this t_step, keeping it feasible (the paper's cost).

        Returns (u, min margin, min normal) verified at 500 Hz, or None if nothing improved.
        """
        settings = self.settings
        self.deadline = deadline
        self.jerk_weight = 1.0
        values = self._values(u)
        start_cost = cost = self._jerk_cost(u)
        proximal = settings.proximal_weight
        for _ in range(settings.polish_iterations):
            if self._out_of_time():
                break
            rows, low, high, unit = self._rows(u)
            _, w_new, _, _ = self._solve_qp(u, values, proximal, rows, low, high, unit)
            if w_new is None:
                break
            step = (w_new * self.scale).reshape(self.k, self.n) - u
            for fraction in settings.line_search_fractions:
                u_try = u + fraction * step
                values_try = self._values(u_try)
                if self._violation(values_try) == 0.0 and self._jerk_cost(u_try) < cost:
                    break
            else:
                break
            improvement = cost - self._jerk_cost(u_try)
            u, values, cost = u_try, values_try, self._jerk_cost(u_try)
            if improvement < 1e-3 * start_cost:
                break
        if cost >= start_cost or self._out_of_time():
            return None
        ok, margin, normal, _ = self.planner._verify(
            self.problem, self.q_start, u, self.t, self.v_max, self.lower, self.upper
        )
        return (u, margin, normal) if ok else None


def make_planner(robot, **changes) -> TransportPlanner:
    """A prototype planner with these FastOptions changed (for bench --planner MODULE:FACTORY)."""
    return TransportPlanner(robot, PlannerSettings(), dataclasses.replace(FastOptions(), **changes))


# Factories for bench_planner_general.py --planner research.planning.planner_fast:NAME -------------------
def baseline(robot) -> TransportPlanner:
    """The prototype with every change off: the planner as on main (same durations, bit for bit)."""
    return TransportPlanner(robot, PlannerSettings(), BASELINE_OPTIONS)


def _only(settings_changes=None, **changes):
    """A factory: the baseline with these FastOptions (and PlannerSettings) changed."""
    def factory(robot):
        settings = dataclasses.replace(PlannerSettings(), **(settings_changes or {}))
        return TransportPlanner(robot, settings, dataclasses.replace(BASELINE_OPTIONS, **changes))
    return factory


# Each change alone.
only_qp_cap = _only(qp_max_iter=100)
only_point_maps = _only(cached_point_maps=True)
only_lean_rows = _only(lean_friction_rows=True)
only_fast_verification = _only(fast_verification=True)
only_split_rows = _only(split_rows=True)
only_projection = _only(project_initial_guess=True)
only_safe_bracket = _only(safe_upper_bracket=True)
only_equilibration_1 = _only({"qp_equilibration_iterations": 1})
only_equilibration_2 = _only({"qp_equilibration_iterations": 2})
only_working_band_03 = _only({"working_band": 0.3})

# The current planner under perturbations that change nothing but rounding-level details of its path:
# how far its own time-optimal durations move (the noise floor of any per-task duration comparison).
perturbed_start_up = _only({"initial_t_step": 0.2501})
perturbed_start_down = _only({"initial_t_step": 0.2499})
tighter_qp_tolerance = _only({"qp_eps_abs": 1e-6})

# The changes that keep the search's decisions (same durations), and combinations with those that do not.
_ENGINEERING = {"qp_max_iter": 100, "cached_point_maps": True, "lean_friction_rows": True, "fast_verification": True,
                "split_rows": True}
engineering = _only(**_ENGINEERING)
engineering_without_split = _only(**{**_ENGINEERING, "split_rows": False})
engineering_tight_qp = _only({"qp_eps_abs": 1e-6}, **_ENGINEERING)
engineering_safe_bracket = _only(safe_upper_bracket=True, **_ENGINEERING)
engineering_safe_tight = _only({"qp_eps_abs": 1e-6}, safe_upper_bracket=True, **_ENGINEERING)
engineering_all = _only({"qp_eps_abs": 1e-6}, safe_upper_bracket=True, project_initial_guess=True, **_ENGINEERING)
engineering_cache = _only(solution_cache=True, **_ENGINEERING)
engineering_tight_cache = _only({"qp_eps_abs": 1e-6}, solution_cache=True, **_ENGINEERING)
