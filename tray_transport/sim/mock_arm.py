"""A simulated UR arm that executes trajectories as the joint trajectory controller does.

Times are seconds on the driver's clock (the node passes times relative to its start, so
that float64 keeps sub-nanosecond resolution). Observers registered with `add_observer`
are told each state the arm reports, which is where the tray physics and the synthetic
microphone attach.

A trajectory is accepted in two steps, so that the checks may run in another thread than
the one that reports the arm's state: `prepare` builds and checks the motion that would be
executed from the arm's state at the takeover instant (a pure function of what the arm has
accepted so far), and `commit` installs it, unless the arm has already reported a state
past that instant (the check would then be of a motion that can no longer be executed).
`submit` does both at once.
"""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Callable, Sequence

import numpy as np

from tray_transport.model import trajectory as jtc
from tray_transport.model.trajectory import Interpolant, JointTrajectoryData, TrajectoryRejected

StateObserver = Callable[[float, np.ndarray, np.ndarray, np.ndarray], None]


@dataclasses.dataclass(frozen=True, eq=False)
class Takeover:
    """A checked trajectory, ready to replace what the arm runs from `takeover_time` (s) on."""

    start_time: float  # s: where the trajectory's time_from_start 0 lies on the arm's clock
    takeover_time: float  # s: when it replaces the running motion (>= start_time)
    executed: JointTrajectoryData  # the motion from takeover_time on (t = 0 there), arm's joint order
    interpolant: Interpolant
    basis: int  # the arm's count of accepted trajectories it was checked against


class MockArm:
    def __init__(
        self,
        joint_names: Sequence[str],
        initial_positions,
        lower=None,
        upper=None,
        velocity_limit=None,
        acceleration_limit=None,
    ):
        """Limits per joint: positions (rad), velocities (rad/s), accelerations (rad/s^2); None: unchecked."""
        self.joint_names = tuple(joint_names)
        self.lower, self.upper = lower, upper
        self.velocity_limit, self.acceleration_limit = velocity_limit, acceleration_limit
        initial = np.asarray(initial_positions, dtype=float)
        if initial.shape != (len(self.joint_names),):
            raise ValueError(f"initial positions need {len(self.joint_names)} values, got {initial.shape}")
        self._hold = initial  # state held when no trajectory runs
        # Accepted motions as (takeover time, executed motion, its interpolant); each runs from its takeover.
        self._plans: list[tuple[float, JointTrajectoryData, Interpolant]] = []
        self._accepted = 0
        self._last_report = -np.inf
        self._observers: list[StateObserver] = []
        # Held while the arm reports (observers included) and while a trajectory is installed.
        self.lock = threading.RLock()

    def add_observer(self, observer: StateObserver) -> None:
        self._observers.append(observer)

    def prepare(self, trajectory: JointTrajectoryData, start_time: float, takeover_time: float) -> Takeover:
        """Check `trajectory` (starting at `start_time`, s) as executed from the arm's state at `takeover_time`.

        The state is that of the motion the arm would run at takeover_time (what was accepted
        to start before it); the executed motion is the JTC's from there (`executed_motion`),
        refused (TrajectoryRejected) for a position jump, and checked against the arm's limits
        at 500 Hz, a velocity step at the takeover included. The arm is not changed.
        """
        jtc.validate(trajectory, self.joint_names)
        ordered = trajectory.reordered(self.joint_names)
        with self.lock:
            plans, hold, basis = self._plans, self._hold, self._accepted
        q, qd, qdd = _state_at([p for p in plans if p[0] < takeover_time], hold, takeover_time)
        executed = jtc.executed_motion(ordered, takeover_time - start_time, q, qd, qdd)
        if self.lower is not None:
            jtc.check_motion(
                executed, self.lower, self.upper, self.velocity_limit, self.acceleration_limit, initial_velocity=qd
            )
        return Takeover(start_time, takeover_time, executed, Interpolant(executed), basis)

    def commit(self, takeover: Takeover) -> bool:
        """Install a prepared trajectory; False (nothing changed) if the arm has reported past its
        takeover or accepted another trajectory since it was prepared."""
        with self.lock:
            if self._last_report > takeover.takeover_time or self._accepted != takeover.basis:
                return False
            # It replaces whatever would run from its takeover on.
            kept = [plan for plan in self._plans if plan[0] < takeover.takeover_time]
            self._plans = kept + [(takeover.takeover_time, takeover.executed, takeover.interpolant)]
            self._accepted += 1
            return True

    def submit(self, trajectory: JointTrajectoryData, start_time: float, now: float) -> Takeover:
        """Accept `trajectory` to start at `start_time` (s), replacing any running one, now.

        It takes over at start_time, or at `now` if that is later (a late trajectory).
        Raises TrajectoryRejected, leaving the arm as it was, when the trajectory breaks the
        controller's rules or the joint limits as executed, or is over before `now`.
        """
        if start_time + trajectory.duration < now:
            raise TrajectoryRejected(
                f"trajectory already over: it starts {now - start_time:.3f} s ago and lasts {trajectory.duration:.3f} s"
            )
        takeover = self.prepare(trajectory, start_time, max(start_time, now))
        if not self.commit(takeover):
            raise TrajectoryRejected("the arm has already run past the takeover instant")
        return takeover

    def sample_at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The state at time t without advancing the arm (any t, for sub-stepping physics)."""
        with self.lock:
            plans, hold = self._plans, self._hold
        return _state_at(plans, hold, t)

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint positions (rad), velocities (rad/s) and accelerations (rad/s^2) at time t.

        Times must not decrease between calls: once the last trajectory is over, the arm
        holds its final position and forgets the trajectory.
        """
        with self.lock:
            q, qd, qdd = self.sample_at(t)
            self._advance(t, q)
            return q, qd, qdd

    def _advance(self, t: float, q: np.ndarray) -> None:
        self._last_report = max(self._last_report, t)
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
        with self.lock:
            q, qd, qdd = self.sample_at(t)
            for observer in self._observers:
                observer(t, q, qd, qdd)
            self._advance(t, q)
            return q, qd, qdd


def _state_at(plans, hold: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The state at t of the latest of `plans` that has taken over by then, else `hold` at rest."""
    running = [(t0, interpolant) for t0, _, interpolant in plans if t0 <= t]
    if not running:
        zeros = np.zeros_like(hold)
        return hold.copy(), zeros, zeros.copy()
    t0, interpolant = running[-1]
    return interpolant.at(t - t0)
