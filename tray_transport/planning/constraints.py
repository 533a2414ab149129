"""The constraints of the SQP at one t_step: joint-space rows (linear) and friction rows (linearised).

Variables are the scaled accelerations w = u / a_max (each in [-1, 1]) plus one shared slack
sigma >= 0 that relaxes every friction and lift-off row (an exact l-infinity penalty keeps it
at zero when it can be). Joint-space rows (jerk, velocity, position and acceleration limits,
goal and rest) are linear in w and stay hard. Constraint points are the waypoints 1..H-1,
`interior_points` per step, and the points the 500 Hz check added (the end points are fixed
states at rest).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from tray_transport.model.robot import TrayRobot
from tray_transport.physics.tray_axes import friction_rows, friction_values
from tray_transport.planning.grid import Grid, UnitStep
from tray_transport.planning.problem import TransportProblem
from tray_transport.planning.settings import PlannerSettings

ONE_SIDED = 1e6  # the upper bound of one-sided rows (ProxSuite wants finite bounds)
# Velocity and position rows are this far inside the robot's limits (relative, and rad), so that
# a QP solution meeting them to its tolerance (1e-5) is inside the limits.
LIMIT_MARGIN = 1e-3


@dataclasses.dataclass(frozen=True)
class JointLimits:
    """The limits every row and check uses (rad, rad/s, rad/s^2, rad/s^3, per joint)."""

    a_max: np.ndarray
    j_max: np.ndarray
    v_max: np.ndarray  # LIMIT_MARGIN inside the velocity limit
    lower: np.ndarray  # LIMIT_MARGIN inside the position limits
    upper: np.ndarray

    @classmethod
    def of(cls, robot: TrayRobot, settings: PlannerSettings) -> JointLimits:
        n = len(robot.joint_names)
        return cls(
            settings.acceleration_limit * np.ones(n),
            settings.jerk_limit * np.ones(n),
            settings.velocity_scale * robot.velocity_limit * (1 - LIMIT_MARGIN),
            robot.lower + LIMIT_MARGIN,
            robot.upper - LIMIT_MARGIN,
        )


@dataclasses.dataclass
class QPRows:
    """Inequality rows low <= [linear; nonlinear] @ (w, sigma) <= high; `unit` measures each row's slack.

    The linear rows (one point set's, shared by its linearisations) are held, not copied.
    """

    linear: np.ndarray  # (L, K n + 1)
    nonlinear: np.ndarray  # (R - L, K n + 1): the linearised friction and lift-off rows, then sigma >= 0
    low: np.ndarray  # (R,)
    high: np.ndarray
    unit: np.ndarray

    def activity(self, x: np.ndarray) -> np.ndarray:
        """Every row times x (R,)."""
        return np.concatenate([self.linear @ x, self.nonlinear @ x])

    def select(self, mask: np.ndarray) -> np.ndarray:
        """The rows where mask (R,) holds."""
        n_linear = len(self.linear)
        return np.vstack([self.linear[mask[:n_linear]], self.nonlinear[mask[n_linear:]]])

    @property
    def matrix(self) -> np.ndarray:
        """All rows (R, K n + 1), stacked."""
        return np.vstack([self.linear, self.nonlinear])


class StepConstraints:
    """The constraint rows at one t_step, for a growing set of constraint points."""

    def __init__(
        self,
        robot: TrayRobot,
        settings: PlannerSettings,
        problem: TransportProblem,
        q_start: np.ndarray,
        q_goal: np.ndarray,
        t_step: float,
    ):
        self.robot, self.settings, self.problem = robot, settings, problem
        self.n, self.horizon = len(robot.joint_names), settings.horizon
        self.k = self.horizon - 1
        self.n_u = self.k * self.n
        self.q_start, self.t = q_start, t_step
        self.grid = Grid(self.horizon, t_step)
        self.limits = JointLimits.of(robot, settings)
        self.scale = np.tile(self.limits.a_max, self.k)  # u = scale * w
        unit = UnitStep.cached(self.horizon, self.n, settings.acceleration_limit, settings.jerk_limit)
        self.jerk_rows = unit.jerk_rows / t_step  # (H n, K n) in w
        n = self.n
        self.equality = np.zeros((2 * n, self.n_u + 1))  # goal and rest rows
        self.equality[:, : self.n_u] = unit.goal_rows * np.repeat([t_step**2, t_step], n)[:, None]
        self.equality_rhs = np.concatenate([q_goal - q_start, np.zeros(n)])
        self.objects = problem.objects if problem.friction is not None else []
        self.centroids = np.array([o.centroid for o in self.objects], dtype=float).reshape(-1, 3)
        self.mu_s = np.array([o.mu_s for o in self.objects], dtype=float)
        interior = np.arange(1, settings.interior_points + 1) / (settings.interior_points + 1)
        self.base_points = np.concatenate(
            [np.arange(1.0, self.horizon), (np.arange(self.horizon)[:, None] + interior).ravel()]
        )

    def set_points(self, extra_points: np.ndarray) -> None:
        """Constraint points (in steps): the base ones and `extra_points`; the linear rows that depend on them."""
        points = np.unique(np.concatenate([self.base_points, extra_points]))
        self.points = points[(points > 0.0) & (points < self.horizon)]
        count = len(self.points)
        self.eq_map, self.ev_map, self.ea_map = self.grid.at_cached(self.points)
        limits = self.limits
        # Linear rows in w, with bounds and the unit their slack is measured in:
        # jerk, velocity, position (relative to q_start) and acceleration limits.
        self.state_maps = np.stack([self.eq_map, self.ev_map, self.ea_map], axis=2)  # (P, K, 3)
        n, n_u, n_jerk = self.n, self.n_u, len(self.jerk_rows)
        self.linear_matrix = np.zeros((n_jerk + 2 * count * n + n_u, n_u + 1))  # the slack column is 0
        self.linear_matrix[:n_jerk, :n_u] = self.jerk_rows
        for block, state_map in enumerate((self.ev_map, self.eq_map)):
            start = n_jerk + block * count * n
            rows = self.linear_matrix[start : start + count * n, :n_u].reshape(count, n, self.k, n)
            rows[:, np.arange(n), :, np.arange(n)] = state_map * limits.a_max[:, None, None]  # per_joint(map) * scale
        self.linear_matrix[-n_u:, :n_u] = np.eye(n_u)
        ones = np.ones(self.n_u)
        self.linear_low = np.concatenate(
            [
                np.tile(-limits.j_max, self.horizon),
                np.tile(-limits.v_max, count),
                np.tile(limits.lower - self.q_start, count),
                -ones,
            ]
        )
        self.linear_high = np.concatenate(
            [
                np.tile(limits.j_max, self.horizon),
                np.tile(limits.v_max, count),
                np.tile(limits.upper - self.q_start, count),
                ones,
            ]
        )
        self.linear_unit = np.concatenate(
            [np.tile(limits.j_max, self.horizon), np.tile(limits.v_max, count), np.full(count * self.n, 1.0), ones]
        )

    def states(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, qd, qdd) at the constraint points, each (P, 6)."""
        return self.q_start + self.eq_map @ u, self.ev_map @ u, self.ea_map @ u

    def values(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """(cone h, normal s) at the points, each (P, m) in m/s^2; None without objects."""
        if not self.objects:
            return None
        return friction_values(self.robot, *self.states(u), self.centroids, self.mu_s, self.problem.friction)

    def violation(self, values: tuple[np.ndarray, np.ndarray] | None) -> float:
        """The largest friction or lift-off violation (m/s^2) of `values`, 0 if none."""
        if values is None:
            return 0.0
        cone, normal = values
        return float(max(0.0, -cone.min(), (self.settings.lift_off_epsilon - normal).max()))

    def meets_joint_rows(self, u: np.ndarray) -> bool:
        """Whether u meets the goal, rest and every joint limit row to the QP's tolerance."""
        w = np.append(u.ravel() / self.scale, 0.0)
        tolerance = self.settings.qp_eps_abs
        activity = self.linear_matrix @ w
        return bool(
            np.all(np.abs(self.equality @ w - self.equality_rhs) <= tolerance)
            and np.all(activity >= self.linear_low - tolerance)
            and np.all(activity <= self.linear_high + tolerance)
        )

    def rows(self, u: np.ndarray) -> QPRows:
        """All inequality rows in (w, sigma), their bounds and slack units, linearised at u.

        The last row is sigma >= 0; every nonlinear row carries +sigma.
        """
        settings = self.settings
        n_linear = len(self.linear_low)
        kinds = []
        if self.objects:
            rows = friction_rows(self.robot, *self.states(u), self.centroids, self.mu_s, self.problem.friction)
            kinds = [
                (rows.cone, rows.cone_jacobian, settings.friction_buffer),
                (rows.normal, rows.normal_jacobian, settings.lift_off_epsilon),
            ]
        n_per_kind = kinds[0][0].size if kinds else 0
        nonlinear = np.zeros((2 * n_per_kind + 1, self.n_u + 1))
        nonlinear[:, self.n_u] = 1.0  # the shared slack relaxes every nonlinear row; the last is sigma >= 0
        low = np.empty(n_linear + len(nonlinear))
        low[:n_linear] = self.linear_low
        low[-1] = 0.0
        for kind, (value, derivative, target) in enumerate(kinds):
            start = kind * n_per_kind
            # Chain rule through the affine state maps: (P, 1, K, 3) @ (P, m, 3, 6) -> (P, m, K, 6).
            jacobian = (self.state_maps[:, None] @ derivative).reshape(-1, self.n_u)
            nonlinear[start : start + n_per_kind, : self.n_u] = jacobian * self.scale
            low[n_linear + start : n_linear + start + n_per_kind] = target - value.ravel() + jacobian @ u.ravel()
        high = low + ONE_SIDED
        high[:n_linear] = self.linear_high
        unit = np.full(len(low), settings.friction_band_unit)
        unit[:n_linear] = self.linear_unit
        unit[-1] = 1.0
        return QPRows(self.linear_matrix, nonlinear, low, high, unit)
