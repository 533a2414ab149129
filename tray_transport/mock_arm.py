"""A simulated UR arm that executes trajectories exactly as the joint trajectory controller does.

Times are seconds on the driver's clock (the node passes times relative to its start, so
that float64 keeps sub-nanosecond resolution). Observers registered with `add_observer`
are told each state the arm reports, which is where the tray physics and the synthetic
microphone attach.
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from tray_transport import trajectory as jtc
from tray_transport.trajectory import Interpolant, JointTrajectoryData, TrajectoryRejected

StateObserver = Callable[[float, np.ndarray, np.ndarray, np.ndarray], None]


class MockArm:
    def __init__(
        self,
        joint_names: Sequence[str],
        initial_positions,
        lower=None,
        upper=None,
        velocity_limit=None,
    ):
        self.joint_names = tuple(joint_names)
        self.lower, self.upper, self.velocity_limit = lower, upper, velocity_limit
        initial = np.asarray(initial_positions, dtype=float)
        if initial.shape != (len(self.joint_names),):
            raise ValueError(f"initial positions need {len(self.joint_names)} values, got {initial.shape}")
        self._hold = initial  # state held when no trajectory runs
        # Accepted trajectories as (start time, trajectory, its interpolant); each takes over from its start.
        self._plans: list[tuple[float, JointTrajectoryData, Interpolant]] = []
        self._observers: list[StateObserver] = []

    def add_observer(self, observer: StateObserver) -> None:
        self._observers.append(observer)

    def submit(self, trajectory: JointTrajectoryData, start_time: float, now: float) -> None:
        """Accept `trajectory` to start at `start_time` (s), replacing any running one.

        Raises TrajectoryRejected, leaving the arm as it was, when the trajectory breaks the
        controller's rules or the joint limits, or is over before `now`.
        """
        jtc.validate(trajectory, self.joint_names, self.lower, self.upper, self.velocity_limit)
        if start_time + trajectory.duration < now:
            raise TrajectoryRejected(
                f"trajectory already over: it starts {now - start_time:.3f} s ago and lasts {trajectory.duration:.3f} s"
            )
        ordered = trajectory.reordered(self.joint_names)
        q, qd, qdd = self.sample_at(start_time)
        # A trajectory replaces whatever would run from its start time on.
        self._plans = [entry for entry in self._plans if entry[0] < start_time]
        executed = ordered.with_start_state(q, qd, qdd)
        self._plans.append((start_time, executed, Interpolant(executed)))

    def sample_at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The state at time t without advancing the arm (any t, for sub-stepping physics)."""
        running = [(t0, interpolant) for t0, _, interpolant in self._plans if t0 <= t]
        if not running:
            zeros = np.zeros_like(self._hold)
            return self._hold.copy(), zeros, zeros.copy()
        t0, interpolant = running[-1]
        return interpolant.at(t - t0)

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint positions (rad), velocities (rad/s) and accelerations (rad/s^2) at time t.

        Times must not decrease between calls: once the last trajectory is over, the arm
        holds its final position and forgets the trajectory.
        """
        q, qd, qdd = self.sample_at(t)
        self._forget_finished(t, q)
        return q, qd, qdd

    def _forget_finished(self, t: float, q: np.ndarray) -> None:
        if self._plans and t >= self._plans[-1][0] + self._plans[-1][1].duration:
            self._hold = q.copy()
            self._plans = []

    def executing(self, t: float) -> bool:
        return any(t0 <= t < t0 + plan.duration for t0, plan, _ in self._plans[-1:])

    def report(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The state at t, passed on to every observer (call once per published sample).

        Observers run before a finished trajectory is forgotten, so they may sample the
        motion between the previous report and t (sample_at) to sub-step their own models.
        """
        q, qd, qdd = self.sample_at(t)
        for observer in self._observers:
            observer(t, q, qd, qdd)
        self._forget_finished(t, q)
        return q, qd, qdd
