"""The check of the executed motion at the controller's rate (500 Hz).

The joint trajectory controller's quintic through the waypoints is the planner's piecewise
cubic (planning.grid), so sampling that cubic at `check_rate` from 0 to the end is what the
robot executes. A sample breaks the check when a joint leaves its (margined) position or
velocity limit, or an object leaves its friction cone or lifts off; the worst sample of each
run of violating samples becomes a constraint point of the SQP, which then continues, so a
returned trajectory has no violation at 500 Hz by construction.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from tray_transport.model.robot import TrayRobot
from tray_transport.physics.friction import friction_margin
from tray_transport.planning.constraints import JointLimits
from tray_transport.planning.grid import Grid
from tray_transport.planning.problem import TransportProblem
from tray_transport.planning.settings import PlannerSettings

VELOCITY_TOLERANCE = 1e-9  # rad/s: rounding of a sample exactly at the (margined) limit


def sample_motion(
    horizon: int, q_start: np.ndarray, u: np.ndarray, t_step: float, rate: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The executed motion (times, q, qd, qdd) at `rate` Hz from 0 to the end, for free accelerations u (K, 6).

    The constant-jerk cubic of each step from the waypoint states: the same motion as
    Grid.at(times / t_step) @ u, without its (samples x K) maps.
    """
    duration = t_step * horizon
    times = np.append(np.arange(0.0, duration, 1.0 / rate), duration)
    positions, velocities, accelerations = Grid(horizon, t_step).states(q_start, u)
    steps = times / t_step
    index = np.minimum(np.floor(steps).astype(int), horizon - 1)
    tau = ((steps - index) * t_step)[:, None]
    a0, v0 = accelerations[index], velocities[index]
    jerk = (accelerations[index + 1] - a0) / t_step
    q = positions[index] + tau * (v0 + tau * (a0 / 2 + tau * jerk / 6))
    return times, q, v0 + tau * (a0 + tau * jerk / 2), a0 + tau * jerk


@dataclasses.dataclass
class CheckResult:
    """ok: no sample violates; the minimum friction margin and normal acceleration (m/s^2, inf
    without objects); the points (in steps) to add as constraints where it failed."""

    ok: bool
    min_margin: float
    min_normal: float
    points: np.ndarray


class Verification:
    """The 500 Hz check of one problem's motions: called with (u, t_step) only."""

    def __init__(self, robot: TrayRobot, settings: PlannerSettings, problem: TransportProblem, q_start: np.ndarray):
        self.robot, self.settings, self.problem, self.q_start = robot, settings, problem, q_start
        self.limits = JointLimits.of(robot, settings)
        # With 'none' the Coulomb margin is still reported (it says how far the motion slips).
        self.centroids = np.array([o.centroid for o in problem.objects], dtype=float)
        self.mu_s = np.array([o.mu_s for o in problem.objects], dtype=float)

    def __call__(self, u: np.ndarray, t_step: float) -> CheckResult:
        settings, limits, problem = self.settings, self.limits, self.problem
        times, q, qd, qdd = sample_motion(settings.horizon, self.q_start, u, t_step, settings.check_rate)
        bad = np.any(np.abs(qd) > limits.v_max + VELOCITY_TOLERANCE, axis=1) | np.any(
            (q < limits.lower) | (q > limits.upper), axis=1
        )
        margin_min, normal_min = math.inf, math.inf
        margins = None
        if len(problem.objects):
            margins, normals = friction_margin(self.robot, q, qd, qdd, self.centroids, self.mu_s, problem.friction)
            margin_min, normal_min = float(margins.min()), float(normals.min())
            if problem.friction is not None:
                bad |= np.any(margins < 0.0, axis=1) | np.any(normals < settings.lift_off_epsilon, axis=1)
        if not np.any(bad):
            return CheckResult(True, margin_min, normal_min, np.empty(0))
        # Add the worst sample of every run of consecutive violating samples.
        index = np.flatnonzero(bad)
        runs = np.split(index, np.flatnonzero(np.diff(index) > 1) + 1)
        score = margins.min(axis=1) if margins is not None else np.zeros(len(times))
        worst = [run[np.argmin(score[run])] for run in runs]
        return CheckResult(False, margin_min, normal_min, times[worst] / t_step)
