"""Joint trajectories as the ros2_control joint trajectory controller (JTC) sees them.

`JointTrajectoryData` is the message-free form of trajectory_msgs/JointTrajectory: times in
s from the trajectory start, positions in rad, optional velocities (rad/s) and
accelerations (rad/s^2), columns in the order of `joint_names`. `validate` applies the
checks the JTC applies before accepting a trajectory, plus joint limits; `sample` evaluates
the JTC's interpolation: linear between points with positions only, cubic (Hermite) with
velocities, quintic with velocities and accelerations.

What a controller executes is not the message but the motion from its state at the instant
the trajectory takes over: `executed_motion` builds it as the JTC does (Jazzy's
Trajectory::sample), refusing a position jump, and `check_motion` checks it against the
position, velocity and acceleration limits at the controller rate.
"""

from __future__ import annotations

import bisect
import dataclasses
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

MAX_TRAJECTORY_DURATION = 600.0  # s: longer trajectories are refused, the checks at 500 Hz stay bounded
MAX_TRAJECTORY_POINTS = 30_000  # a minute of points at the controller's 500 Hz: more are refused
JUMP_TOLERANCE = 1e-6  # rad: the most the executed motion may start away from the arm's state
CONTROL_PERIOD = 0.002  # s: the UR e-Series controller's cycle (500 Hz)
_CHUNK = 8192  # samples evaluated at once: bounded memory, and short numpy calls for other threads


class TrajectoryRejected(ValueError):
    """The trajectory is not executable; the message says why."""


@dataclasses.dataclass
class JointTrajectoryData:
    joint_names: tuple[str, ...]
    times: np.ndarray  # (K,) s from the trajectory start
    positions: np.ndarray  # (K, n) rad
    velocities: np.ndarray | None = None  # (K, n) rad/s
    accelerations: np.ndarray | None = None  # (K, n) rad/s^2

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def reordered(self, joint_names: Sequence[str]) -> JointTrajectoryData:
        """The same trajectory with its columns in the order of `joint_names`."""
        index = [self.joint_names.index(name) for name in joint_names]

        def pick(columns):
            return None if columns is None else columns[:, index]

        return JointTrajectoryData(
            tuple(joint_names), self.times, self.positions[:, index], pick(self.velocities), pick(self.accelerations)
        )

    def with_start_state(
        self, positions: ArrayLike, velocities: ArrayLike | None = None, accelerations: ArrayLike | None = None
    ) -> JointTrajectoryData:
        """The trajectory prefixed by the state at t = 0, as the JTC does when the first point is later.

        The JTC interpolates from the state it holds when the trajectory starts to the first
        point; a first point at t = 0 replaces that state.
        """
        if self.times[0] <= 0.0:
            return self
        n = len(self.joint_names)
        velocities = np.zeros(n) if velocities is None else np.asarray(velocities, dtype=float)
        accelerations = np.zeros(n) if accelerations is None else np.asarray(accelerations, dtype=float)
        stack = lambda first, rest: None if rest is None else np.vstack([first, rest])  # noqa: E731
        return JointTrajectoryData(
            self.joint_names,
            np.concatenate([[0.0], self.times]),
            np.vstack([np.asarray(positions, dtype=float), self.positions]),
            stack(velocities, self.velocities),
            stack(accelerations, self.accelerations),
        )


def validate(
    trajectory: JointTrajectoryData,
    expected_joints: Sequence[str],
    lower: ArrayLike | None = None,
    upper: ArrayLike | None = None,
    velocity_limit: ArrayLike | None = None,
    check_rate: float = 500.0,
) -> None:
    """Raise TrajectoryRejected with the reason, as the JTC and the joint limits would.

    Checks joint names (count, unknown, duplicated), an empty trajectory, more than
    MAX_TRAJECTORY_POINTS points, non-finite values, time_from_start strictly increasing, a
    duration over MAX_TRAJECTORY_DURATION, a nonzero final velocity, and — if limits are given —
    positions (rad) and velocities (rad/s) of the trajectory's own interpolation from its
    first point on (`check_motion`). What a controller executes starts from its state before
    the first point: check that with `executed_motion` and `check_motion`.
    """
    names = list(trajectory.joint_names)
    if len(names) != len(expected_joints):
        raise TrajectoryRejected(
            f"joint count mismatch: trajectory has {len(names)} joints, the controller {len(expected_joints)}"
        )
    unknown = sorted(set(names) - set(expected_joints))
    if unknown:
        raise TrajectoryRejected(f"unknown joints {unknown}; expected {list(expected_joints)}")
    if len(set(names)) != len(names):
        raise TrajectoryRejected(f"duplicate joint names in {names}")
    if len(trajectory.times) == 0:
        raise TrajectoryRejected("empty trajectory: no points")
    if len(trajectory.times) > MAX_TRAJECTORY_POINTS:
        raise TrajectoryRejected(
            f"trajectory of {len(trajectory.times)} points; at most {MAX_TRAJECTORY_POINTS} are accepted"
        )
    for field in ("times", "positions", "velocities", "accelerations"):
        values = getattr(trajectory, field)
        if values is not None and not np.all(np.isfinite(values)):
            raise TrajectoryRejected(f"non-finite {field} in the trajectory")
    if np.any(trajectory.times < 0.0):
        raise TrajectoryRejected("negative time_from_start")
    if np.any(np.diff(trajectory.times) <= 0.0):
        bad = int(np.argmax(np.diff(trajectory.times) <= 0.0)) + 1
        raise TrajectoryRejected(f"time_from_start not strictly increasing at point {bad}")
    if trajectory.duration > MAX_TRAJECTORY_DURATION:
        raise TrajectoryRejected(
            f"trajectory lasts {trajectory.duration:.6g} s; at most {MAX_TRAJECTORY_DURATION:.0f} s is accepted"
        )
    # The JTC allows |v| up to machine epsilon at the end.
    if trajectory.velocities is not None and np.any(np.abs(trajectory.velocities[-1]) > np.finfo(float).eps):
        raise TrajectoryRejected("nonzero velocity at the last point: the trajectory must end at rest")
    if lower is None:
        return
    check_motion(trajectory.reordered(expected_joints), lower, upper, velocity_limit, check_rate=check_rate)


def executed_motion(
    trajectory: JointTrajectoryData,
    lateness: float,
    positions: ArrayLike,
    velocities: ArrayLike | None = None,
    accelerations: ArrayLike | None = None,
    tolerance: float = JUMP_TOLERANCE,
) -> JointTrajectoryData:
    """The motion the JTC executes when `trajectory` takes over `lateness` s after its start.

    positions (rad), velocities (rad/s) and accelerations (rad/s^2) are the arm's state at
    the takeover (velocities and accelerations None: at rest); the result's times are s from
    the takeover and its first point is that state, or where the trajectory is then.

    As the JTC's Trajectory::sample (Jazzy): while the first point is still ahead
    (time_from_start > lateness) the controller interpolates from its state at the takeover
    to it, then along the points; otherwise it samples the trajectory at `lateness` at once,
    which is a jump unless the arm is there already. A takeover later than the trajectory's
    start comes from a stamp in the past, or from the time the controller takes to accept it.
    TrajectoryRejected for a jump of more than `tolerance` (rad) on any joint.
    """
    if lateness < 0.0:
        raise ValueError(f"lateness {lateness} s: a trajectory cannot take over before its start")
    q = np.asarray(positions, dtype=float)
    times = trajectory.times - lateness
    if times[0] > 0.0:
        shifted = dataclasses.replace(trajectory, times=times)
        return shifted.with_start_state(q, velocities, accelerations)
    q_then, qd_then, qdd_then = (x[0] for x in sample(trajectory, [lateness]))
    jump = np.abs(q_then - q)
    if np.max(jump) > tolerance:
        j = int(np.argmax(jump))
        if lateness == 0.0:
            when = "its first point is at time_from_start 0"
        else:
            when = (
                f"it takes over {lateness:.3f} s after its start (header.stamp in the past, or a late arrival), "
                "past its first point"
            )
        raise TrajectoryRejected(
            f"position jump of {jump[j]:.4g} rad on {trajectory.joint_names[j]} at the takeover: {when}, "
            f"where it is at {q_then[j]:.6f} rad and the arm at {q[j]:.6f} rad; "
            "the controller would jump there in one cycle"
        )
    ahead = times > 0.0

    def prefixed(first, rest):
        return None if rest is None else np.vstack([first, rest[ahead]])

    return JointTrajectoryData(
        trajectory.joint_names,
        np.concatenate([[0.0], times[ahead]]),
        prefixed(q_then, trajectory.positions),
        prefixed(qd_then, trajectory.velocities),
        prefixed(qdd_then, trajectory.accelerations),
    )


def check_motion(
    motion: JointTrajectoryData,
    lower: ArrayLike,
    upper: ArrayLike,
    velocity_limit: ArrayLike | None = None,
    acceleration_limit: ArrayLike | None = None,
    initial_velocity: ArrayLike | None = None,
    check_rate: float = 500.0,
    control_period: float = CONTROL_PERIOD,
) -> None:
    """TrajectoryRejected if `motion` (columns in the limits' order) leaves the joint limits.

    Positions (rad) against [lower, upper], velocities (rad/s) against velocity_limit and,
    if given, accelerations (rad/s^2) against acceleration_limit, each per joint, on the JTC's
    interpolation sampled at `check_rate` Hz from t = 0, at every point (from both sides) and
    at the middle of every segment (so that no segment shorter than a sample goes unseen).
    A velocity step (at a point of a positions-only trajectory, at its end, or at t = 0 from
    `initial_velocity`, the arm's velocity before the motion, rad/s) counts as an acceleration
    of step / `control_period`: what the controller asks for in one cycle.
    """
    names = motion.joint_names
    times = motion.times
    grid = np.append(np.arange(0.0, motion.duration, 1.0 / check_rate), motion.duration)
    at = np.concatenate([grid, times, 0.5 * (times[:-1] + times[1:])])
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    for start in range(0, len(at), _CHUNK):
        t = at[start : start + _CHUNK]
        q, qd, qdd = sample(motion, t)
        _check_bounds(names, q, lower, upper, t, "position", "rad")
        if velocity_limit is not None:
            _check_bounds(names, np.abs(qd), None, np.asarray(velocity_limit, dtype=float), t, "velocity", "rad/s")
        if acceleration_limit is not None:
            _check_bounds(
                names, np.abs(qdd), None, np.asarray(acceleration_limit, dtype=float), t, "acceleration", "rad/s^2"
            )
    _check_bounds(names, motion.positions, lower, upper, times, "position", "rad")
    left, right = _velocities_at_points(motion)
    if velocity_limit is not None:
        _check_bounds(names, np.abs(left), None, np.asarray(velocity_limit, dtype=float), times, "velocity", "rad/s")
    if acceleration_limit is None:
        return
    if initial_velocity is not None:
        left[0] = np.asarray(initial_velocity, dtype=float)
    steps = np.abs(right - left)
    over = steps > np.asarray(acceleration_limit, dtype=float) * control_period + 1e-9
    if np.any(over):
        k, j = np.unravel_index(int(np.argmax(over)), over.shape)
        raise TrajectoryRejected(
            f"acceleration limit exceeded on {names[j]}: a velocity step of {steps[k, j]:.4g} rad/s at "
            f"{times[k]:.3f} s is {steps[k, j] / control_period:.4g} rad/s^2 over one {control_period * 1e3:g} ms "
            f"control cycle (limit {np.broadcast_to(acceleration_limit, (len(names),))[j]:g} rad/s^2)"
        )


def _check_bounds(names, values, lower, upper, times, what: str, unit: str) -> None:
    """TrajectoryRejected naming the first joint whose values (N, n) leave [lower, upper] (1e-9 slack)."""
    over = values > upper + 1e-9
    if lower is not None:
        over |= values < lower - 1e-9
    if not np.any(over):
        return
    j = int(np.argmax(over.any(axis=0)))
    k = int(np.argmax(over[:, j]))
    if what == "position":
        raise TrajectoryRejected(f"position limit exceeded on {names[j]}: {values[k, j]:.4f} rad at {times[k]:.3f} s")
    worst = float(values[over[:, j], j].max())
    raise TrajectoryRejected(f"{what} limit exceeded on {names[j]}: {worst:.3f} {unit}")


def _velocities_at_points(trajectory: JointTrajectoryData) -> tuple[np.ndarray, np.ndarray]:
    """(left, right), each (K, n): the velocity (rad/s) just before and just after each point.

    Before the first point the trajectory is at rest (left[0] = 0), after the last it holds
    still (right[-1] = 0); in between, the ends of the adjacent segments. They differ only
    with positions alone (linear segments), or at the ends.
    """
    count, n = trajectory.positions.shape
    left, right = np.zeros((count, n)), np.zeros((count, n))
    for start in range(0, count - 1, _CHUNK):
        segments = np.arange(start, min(start + _CHUNK, count - 1))
        coefficients = _segment_coefficients(trajectory, segments)
        span = trajectory.times[segments + 1] - trajectory.times[segments]
        right[segments] = coefficients[:, 1]
        left[segments + 1] = np.einsum("sk,skj->sj", _powers(span)[:, 1], coefficients)
    return left, right


def _segment_coefficients(trajectory: JointTrajectoryData, segments: np.ndarray) -> np.ndarray:
    """(len(segments), 6, n) coefficients c_k of q(tau) = sum_k c_k tau^k on each segment, tau in s from its start.

    Segment i runs from point i to point i + 1. The JTC's interpolation: linear with
    positions only, cubic (Hermite) with velocities, quintic with velocities and accelerations.
    """
    p, times = trajectory.positions, trajectory.times
    span = (times[segments + 1] - times[segments])[:, None]
    p0, p1 = p[segments], p[segments + 1]
    coefficients = np.zeros((len(segments), 6, p.shape[1]))
    coefficients[:, 0] = p0
    if trajectory.velocities is None:
        coefficients[:, 1] = (p1 - p0) / span
        return coefficients
    v0, v1 = trajectory.velocities[segments], trajectory.velocities[segments + 1]
    coefficients[:, 1] = v0
    if trajectory.accelerations is None:
        coefficients[:, 2] = (3 * (p1 - p0) - (2 * v0 + v1) * span) / span**2
        coefficients[:, 3] = (2 * (p0 - p1) + (v0 + v1) * span) / span**3
        return coefficients
    a0, a1, T = trajectory.accelerations[segments], trajectory.accelerations[segments + 1], span
    coefficients[:, 2] = 0.5 * a0
    coefficients[:, 3] = (20 * (p1 - p0) - (8 * v1 + 12 * v0) * T - (3 * a0 - a1) * T**2) / (2 * T**3)
    coefficients[:, 4] = (30 * (p0 - p1) + (14 * v1 + 16 * v0) * T + (3 * a0 - 2 * a1) * T**2) / (2 * T**4)
    coefficients[:, 5] = (12 * (p1 - p0) - 6 * (v1 + v0) * T - (a0 - a1) * T**2) / (2 * T**5)
    return coefficients


def _powers(tau: np.ndarray) -> np.ndarray:
    """(N, 3, 6): rows that map a segment's coefficients to (q, qd, qdd) at tau (N,)."""
    tau = tau[:, None]
    k = np.arange(6.0)
    powers = np.zeros((len(tau), 3, 6))
    powers[:, 0] = tau**k
    powers[:, 1, 1:] = k[1:] * tau ** k[:-1]
    powers[:, 2, 2:] = k[2:] * k[1:-1] * tau ** k[:-2]
    return powers


def _rest_states(trajectory: JointTrajectoryData):
    """(first position, velocity, acceleration) held before the first point."""
    zeros = np.zeros(trajectory.positions.shape[1])
    v, a = trajectory.velocities, trajectory.accelerations
    return trajectory.positions[0], zeros if v is None else v[0], zeros if a is None else a[0]


def sample(trajectory: JointTrajectoryData, t: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, velocity and acceleration (each (len(t), n)) at times t (s) by the JTC's interpolation.

    Before the first point the first point's state holds; after the last, the last point's
    position with zero velocity and acceleration.
    """
    t = np.atleast_1d(np.asarray(t, dtype=float))
    times, p = trajectory.times, trajectory.positions
    n = p.shape[1]
    if len(times) == 1:
        q = np.repeat(p[:1], len(t), axis=0)
        return q, np.zeros((len(t), n)), np.zeros((len(t), n))
    segment = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    tau = np.clip(t - times[segment], 0.0, times[segment + 1] - times[segment])
    q, qd, qdd = np.einsum("trk,tkj->rtj", _powers(tau), _segment_coefficients(trajectory, segment))
    before, after = t < times[0], t >= times[-1]
    q[before], qd[before], qdd[before] = _rest_states(trajectory)
    q[after], qd[after], qdd[after] = p[-1], 0.0, 0.0
    return q, qd, qdd


class Interpolant:
    """`sample` for one time at a time: the segments' coefficients built once, ~5 us a call.

    For a simulated controller stepping through a trajectory (the mock driver samples it at
    2 kHz); `at(t)` equals `sample(trajectory, t)` to rounding.
    """

    def __init__(self, trajectory: JointTrajectoryData):
        self._knots = trajectory.times.tolist()
        self._first = _rest_states(trajectory)
        self._last = trajectory.positions[-1]
        segments = np.arange(len(self._knots) - 1)
        self._coefficients = _segment_coefficients(trajectory, segments) if len(segments) else None

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, qd, qdd), each (n,), at time t (s from the trajectory start)."""
        zeros = np.zeros_like(self._last)
        if self._coefficients is None:
            return self._last.copy(), zeros, zeros.copy()
        if t < self._knots[0]:
            return tuple(x.copy() for x in self._first)
        if t >= self._knots[-1]:
            return self._last.copy(), zeros, zeros.copy()
        segment = bisect.bisect_right(self._knots, t) - 1
        tau = t - self._knots[segment]
        t2, t3 = tau * tau, tau * tau * tau
        powers = np.array(
            [
                [1.0, tau, t2, t3, t2 * t2, t3 * t2],
                [0.0, 1.0, 2.0 * tau, 3.0 * t2, 4.0 * t3, 5.0 * t2 * t2],
                [0.0, 0.0, 2.0, 6.0 * tau, 12.0 * t2, 20.0 * t3],
            ]
        )
        q, qd, qdd = powers @ self._coefficients[segment]
        return q, qd, qdd


def minimum_jerk(
    joint_names: Sequence[str], start: ArrayLike, goal: ArrayLike, duration: float, n_points: int = 50
) -> JointTrajectoryData:
    """A rest-to-rest minimum-jerk joint move from `start` to `goal` (rad) over `duration` s.

    s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 with tau = t / duration; points at t > 0 only, so
    the controller interpolates from its current state to the first point.
    """
    start, goal = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    times = np.linspace(duration / n_points, duration, n_points)
    tau = (times / duration)[:, None]
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    ds = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / duration
    dds = (60 * tau - 180 * tau**2 + 120 * tau**3) / duration**2
    delta = goal - start
    return JointTrajectoryData(tuple(joint_names), times, start + s * delta, ds * delta, dds * delta)
