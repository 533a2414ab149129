"""The protocol of control_msgs/action/FollowJointTrajectory as the joint trajectory controller runs it.

Message-free, so that the mock driver's action server stays thin and this is tested without ROS:

- `FollowError`: the result's error codes (the action's constants, same values);
- `GoalRefused`: a goal the server does not execute, with the code and the reason;
- `tolerance_bounds`: a goal's JointTolerance entries as per-joint bounds, with the JTC's
  conventions (0: the server's default, -1: no bound, > 0: the bound; an unknown joint name is
  INVALID_JOINTS, any other negative value INVALID_GOAL);
- `ExecutionMonitor`: the JTC's per-cycle checks of a running goal (path tolerances while the
  trajectory runs, goal tolerances once its time is over, within goal_time_tolerance), giving
  the verdict SUCCESSFUL, PATH_TOLERANCE_VIOLATED or GOAL_TOLERANCE_VIOLATED;
- `smooth_stop`: the motion that brings the arm from a moving state to rest with bounded
  acceleration and jerk (Ruckig's velocity interface), sampled on the controller's grid, for a
  canceled goal and a tolerance violation.

Units: rad, rad/s, rad/s^2, rad/s^3; times in s on the caller's clock. The error is
desired - actual, per joint, as the JTC computes it (the UR's joints are revolute with +-2 pi
ranges, so a plain difference, not the shortest angular distance of a continuous joint).
Accelerations are not checked: the mock reports none, as a UR reports none to the JTC.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Sequence

import numpy as np
import ruckig
from numpy.typing import ArrayLike

from tray_transport.model.trajectory import CONTROL_PERIOD, JointTrajectoryData

NO_BOUND = -1.0  # a JointTolerance value that removes the bound
MAX_STOP_DURATION = 30.0  # s: Ruckig's stop is refused beyond this (it would be a runaway, not a stop)


class FollowError(enum.IntEnum):
    """control_msgs/action/FollowJointTrajectory Result.error_code."""

    SUCCESSFUL = 0
    INVALID_GOAL = -1
    INVALID_JOINTS = -2
    OLD_HEADER_TIMESTAMP = -3
    PATH_TOLERANCE_VIOLATED = -4
    GOAL_TOLERANCE_VIOLATED = -5


class GoalRefused(ValueError):
    """A goal that is not executed: `code` (FollowError) and the reason (the message)."""

    def __init__(self, code: FollowError, reason: str):
        super().__init__(reason)
        self.code = FollowError(code)

    def __str__(self) -> str:
        return f"{self.code.name}: {self.args[0]}"


@dataclasses.dataclass(frozen=True)
class ToleranceEntry:
    """One control_msgs/msg/JointTolerance: the joint's name and its bounds (0 default, -1 none, > 0 bound)."""

    name: str
    position: float = 0.0
    velocity: float = 0.0
    acceleration: float = 0.0


@dataclasses.dataclass(frozen=True)
class Bounds:
    """Per-joint bounds on |desired - actual| in the server's joint order; inf: not checked."""

    position: np.ndarray
    velocity: np.ndarray

    @classmethod
    def unchecked(cls, n: int) -> Bounds:
        return cls(np.full(n, np.inf), np.full(n, np.inf))

    def violation(self, joint_names: Sequence[str], position_error: ArrayLike, velocity_error: ArrayLike) -> str | None:
        """Which joint is out of its bounds and by how much (the first one), or None."""
        for what, error, bound, unit in (
            ("position", position_error, self.position, "rad"),
            ("velocity", velocity_error, self.velocity, "rad/s"),
        ):
            over = np.flatnonzero(np.abs(error) > bound)
            if len(over):
                j = int(over[0])
                return (
                    f"{joint_names[j]} {what} error {float(error[j]):+.6f} {unit} beyond +-{float(bound[j]):g} {unit}"
                )
        return None


def tolerance_bounds(
    entries: Sequence[ToleranceEntry], joint_names: Sequence[str], defaults: Bounds, what: str
) -> Bounds:
    """The bounds a goal's `what` tolerances (path_tolerance, goal_tolerance) ask for, in `joint_names` order.

    A joint the goal does not name keeps its default; 0 keeps the default, -1 removes the
    bound, a positive value replaces it. GoalRefused (INVALID_JOINTS) for a name the server
    does not drive or a joint named twice, (INVALID_GOAL) for a value that is NaN or negative
    other than -1.
    """
    position, velocity = defaults.position.copy(), defaults.velocity.copy()
    seen = set()
    for entry in entries:
        if entry.name not in joint_names:
            raise GoalRefused(FollowError.INVALID_JOINTS, f"{what} names joint {entry.name[:80]!r}, not driven here")
        if entry.name in seen:
            raise GoalRefused(FollowError.INVALID_JOINTS, f"{what} names joint {entry.name!r} twice")
        seen.add(entry.name)
        j = list(joint_names).index(entry.name)
        for field, bounds in (("position", position), ("velocity", velocity), ("acceleration", None)):
            value = float(getattr(entry, field))
            if math.isnan(value) or (value < 0.0 and value != NO_BOUND) or math.isinf(value):
                raise GoalRefused(
                    FollowError.INVALID_GOAL,
                    f"{what} of {entry.name}: {field} {value!r}; give 0 (default), -1 (none) or a finite bound > 0",
                )
            if bounds is None or value == 0.0:
                continue
            bounds[j] = np.inf if value == NO_BOUND else value
    return Bounds(position, velocity)


def goal_time_tolerance_s(seconds: float, default: float) -> float:
    """goal_time_tolerance (s) as the JTC takes it: 0 keeps the default; the result 0 means no time limit."""
    if math.isnan(seconds) or seconds < 0.0:
        raise GoalRefused(FollowError.INVALID_GOAL, f"goal_time_tolerance {seconds!r} s is negative")
    return default if seconds == 0.0 else seconds


@dataclasses.dataclass(frozen=True)
class Verdict:
    code: FollowError
    message: str

    @property
    def succeeded(self) -> bool:
        return self.code is FollowError.SUCCESSFUL


class ExecutionMonitor:
    """The JTC's checks of one running goal, one controller cycle at a time.

    start_time / end_time: when the executed motion starts (its takeover) and when its last
    point is due (s, the caller's clock). While t < end_time each state is checked against the
    path bounds; from end_time on against the goal bounds: inside them the goal succeeded,
    outside them past end_time + goal_time_tolerance (when > 0) it failed; with
    goal_time_tolerance 0 the JTC waits for the arm to come inside the goal bounds, so does this.
    """

    def __init__(
        self,
        joint_names: Sequence[str],
        start_time: float,
        end_time: float,
        path: Bounds,
        goal: Bounds,
        goal_time_tolerance: float,
    ):
        self.joint_names = tuple(joint_names)
        self.start_time, self.end_time = start_time, end_time
        self.path, self.goal, self.goal_time_tolerance = path, goal, goal_time_tolerance

    def check(
        self, t: float, desired_q: ArrayLike, desired_qd: ArrayLike, actual_q: ArrayLike, actual_qd: ArrayLike
    ) -> Verdict | None:
        """The verdict at time t for the desired and actual state (arrays in joint order), or None: go on."""
        if t < self.start_time:
            return None
        position_error = np.asarray(desired_q) - np.asarray(actual_q)
        velocity_error = np.asarray(desired_qd) - np.asarray(actual_qd)
        if t < self.end_time:
            violation = self.path.violation(self.joint_names, position_error, velocity_error)
            if violation:
                return Verdict(
                    FollowError.PATH_TOLERANCE_VIOLATED,
                    f"path tolerance violated at {t - self.start_time:.3f} s: {violation}",
                )
            return None
        violation = self.goal.violation(self.joint_names, position_error, velocity_error)
        if violation is None:
            return Verdict(FollowError.SUCCESSFUL, f"goal reached {t - self.end_time:.3f} s after the trajectory's end")
        late = t - self.end_time
        if self.goal_time_tolerance > 0.0 and late > self.goal_time_tolerance:
            return Verdict(
                FollowError.GOAL_TOLERANCE_VIOLATED,
                f"goal tolerance violated {late:.3f} s after the trajectory's end "
                f"(goal_time_tolerance {self.goal_time_tolerance:g} s): {violation}",
            )
        return None


def smooth_stop(
    joint_names: Sequence[str],
    position: ArrayLike,
    velocity: ArrayLike,
    acceleration: ArrayLike,
    max_acceleration: ArrayLike,
    max_jerk: ArrayLike,
    period: float = CONTROL_PERIOD,
    velocity_limit: ArrayLike | None = None,
) -> JointTrajectoryData:
    """The motion from (position, velocity, acceleration) to rest, time-optimal under the bounds (Ruckig).

    max_acceleration, max_jerk: per joint (or one value for all). Where the arm already
    accelerates harder than max_acceleration, that joint's bound is its current acceleration
    (Ruckig needs the state inside its bounds), so a stop never asks for more than the motion
    it replaces. All joints stop together (Ruckig's time synchronisation). Sampled every
    `period` s, t = 0 at the given state, positions, velocities and accelerations at every
    point, the last at rest.
    """
    q, qd, qdd = (np.asarray(x, dtype=float) for x in (position, velocity, acceleration))
    n = len(q)
    a_max = np.maximum(np.broadcast_to(np.asarray(max_acceleration, dtype=float), (n,)), np.abs(qdd))
    j_max = np.broadcast_to(np.asarray(max_jerk, dtype=float), (n,)).copy()
    if velocity_limit is not None:
        # A joint still accelerating away from rest keeps speeding up while its acceleration is brought to 0:
        # by a0^2 / (2 j). The jerk is raised where that would pass the velocity limit (kept 10 % inside it).
        v_max = np.broadcast_to(np.asarray(velocity_limit, dtype=float), (n,))
        speeding_up = qd * qdd > 0.0
        room = np.maximum(0.9 * v_max - np.abs(qd), 1e-3 * v_max)
        j_max = np.where(speeding_up, np.maximum(j_max, qdd**2 / (2.0 * room)), j_max)
    params = ruckig.InputParameter(n)
    params.control_interface = ruckig.ControlInterface.Velocity
    params.current_position, params.current_velocity, params.current_acceleration = (
        q.tolist(),
        qd.tolist(),
        qdd.tolist(),
    )
    params.target_velocity, params.target_acceleration = [0.0] * n, [0.0] * n
    params.max_velocity = (np.abs(qd) + np.abs(qdd) ** 2 / (2.0 * j_max) + 1.0).tolist()  # not binding
    params.max_acceleration, params.max_jerk = a_max.tolist(), j_max.tolist()
    trajectory = ruckig.Trajectory(n)
    result = ruckig.Ruckig(n).calculate(params, trajectory)
    if result not in (ruckig.Result.Working, ruckig.Result.Finished):
        raise ValueError(f"Ruckig found no stop from velocity {qd.tolist()} ({result})")
    duration = float(trajectory.duration)
    if duration > MAX_STOP_DURATION:
        raise ValueError(f"a stop of {duration:.1f} s: the bounds are too small for the state")
    grid = np.arange(math.ceil(duration / period - 1e-9)) * period
    end = max(duration, period)  # the last point at the stop's end (a stop from rest: one period later)
    times = _with_switching_times(np.append(grid[grid < end - 1e-5], end), trajectory, duration)
    samples = [trajectory.at_time(min(float(t), duration)) for t in times]
    positions = np.array([s[0] for s in samples])
    velocities = np.array([s[1] for s in samples])
    accelerations = np.array([s[2] for s in samples])
    velocities[-1], accelerations[-1] = 0.0, 0.0
    return JointTrajectoryData(tuple(joint_names), times, positions, velocities, accelerations)


def check_joint_names(names: Sequence[str], driven: Sequence[str]) -> None:
    """GoalRefused (INVALID_JOINTS) unless `names` are the driven joints, each once, in any order.

    The JTC's default (allow_partial_joints_goal false): a goal moves every joint of the controller.
    """
    if len(set(names)) != len(names):
        raise GoalRefused(FollowError.INVALID_JOINTS, f"duplicate joint names in {list(names)[:12]}")
    if set(names) != set(driven):
        unknown = sorted(set(names) - set(driven))[:6]
        missing = sorted(set(driven) - set(names))
        raise GoalRefused(
            FollowError.INVALID_JOINTS,
            f"the goal's joints must be the controller's {list(driven)}: unknown {unknown}, missing {missing}",
        )


def check_not_over(stamp: float, duration: float, now: float) -> None:
    """GoalRefused (OLD_HEADER_TIMESTAMP) for a stamped trajectory (stamp > 0, s) already over at `now` (s)."""
    if stamp > 0.0 and stamp + duration < now:
        raise GoalRefused(
            FollowError.OLD_HEADER_TIMESTAMP,
            f"the trajectory started {now - stamp:.3f} s ago (header.stamp) and lasts {duration:.3f} s: it is over",
        )


def _with_switching_times(grid: np.ndarray, trajectory, duration: float, gap: float = 1e-4) -> np.ndarray:
    """`grid` (s) with the instants where a joint's jerk switches added; instants closer than `gap` (s) to one
    kept before them are dropped (the joints' synchronised profiles switch at nearly equal times: a segment of
    nanoseconds would make the interpolation's polynomials blow up), the first and last kept."""
    switches = []
    for profile in trajectory.profiles[0]:
        brake = profile.brake.duration
        switches += list(np.cumsum(profile.brake.t)) if brake > 0 else []
        switches += list(brake + np.cumsum(profile.t))
    inner = [t for t in switches if gap < t < grid[-1] - gap]
    candidates = sorted(set(float(t) for t in grid[1:-1]) | set(inner))
    kept = [float(grid[0])]
    for t in candidates:
        if t - kept[-1] >= gap:
            kept.append(t)
    if grid[-1] - kept[-1] < gap:
        kept.pop()
    kept.append(float(grid[-1]))
    return np.array(kept)
