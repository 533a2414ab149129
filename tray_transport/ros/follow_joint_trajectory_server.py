"""control_msgs/action/FollowJointTrajectory for the mock driver, with the joint trajectory controller's semantics.

The protocol's logic is tray_transport.model.trajectory_following (error codes, tolerances,
the per-cycle checks, the smooth stop); this class ties it to the driver and to rclpy:

- goal: checked at once, in the goal callback, with the checks the topic gets plus the
  action's own: joint names (INVALID_JOINTS), a stamped trajectory already over
  (OLD_HEADER_TIMESTAMP), tolerances and a multi-DOF part (INVALID_GOAL), then the driver's
  own checks of the motion as executed from its takeover state (joint, velocity and
  acceleration limits, the friction cone where on: INVALID_GOAL). A goal that fails is
  rejected, as the JTC's goal_received_callback rejects one (the goal response has no field
  for a reason): the code and the reason go to the driver's log ("goal rejected
  (<CODE>): ..."). A goal that passes is already installed in the arm when it is accepted:
  what runs is exactly what was checked.
- execution: every published state is checked (ExecutionMonitor, at the controller's 500 Hz);
  feedback (desired, actual, error, joint names, header) at `monitor_rate`.
- result: SUCCESSFUL, or PATH_TOLERANCE_VIOLATED / GOAL_TOLERANCE_VIOLATED, after which the
  arm is brought to rest (the smooth stop) as the JTC holds its position.
- preemption: any later trajectory (a new goal or the topic) replaces the running one, as in
  the JTC; the replaced goal is aborted with INVALID_GOAL and "preempted" in error_string
  (rclpy allows CANCELED only after a cancel request).
- cancel: accepted; the arm stops smoothly (smooth_stop, bounded acceleration and jerk, within
  the driver's limits), and the result, CANCELED, comes once the arm is at rest.

The callbacks run in a ReentrantCallbackGroup on the driver's MultiThreadedExecutor; the
500 Hz joint_states timer is in its own group and calls `on_state` for each state it publishes.
"""

from __future__ import annotations

import dataclasses
import threading
import time

import numpy as np
from control_msgs.action import FollowJointTrajectory
from rclpy.action import CancelResponse, GoalResponse
from trajectory_msgs.msg import JointTrajectoryPoint

from tray_transport.model.trajectory import TrajectoryRejected
from tray_transport.model.trajectory_following import (
    Bounds,
    ExecutionMonitor,
    FollowError,
    GoalRefused,
    ToleranceEntry,
    Verdict,
    check_joint_names,
    check_not_over,
    goal_time_tolerance_s,
    smooth_stop,
    tolerance_bounds,
)
from tray_transport.ros.conversions import (
    duration_to_seconds,
    nanoseconds_to_time,
    seconds_to_duration,
    time_to_nanoseconds,
    trajectory_from_msg,
)

PREEMPTED = "preempted: a newer trajectory replaced this goal's"


@dataclasses.dataclass
class _Active:
    """The goal being executed: its checked motion (sim.mock_arm.Takeover) and its monitor."""

    key: int
    takeover: object
    monitor: ExecutionMonitor
    done: threading.Event = dataclasses.field(default_factory=threading.Event)
    verdict: Verdict | None = None
    sample: tuple | None = None  # (t, desired (q, qd, qdd), actual (q, qd)) of the latest state


class FollowJointTrajectoryServer:
    """The action server's logic; `driver` is the MockUR5eDriver node that serves it (`callbacks`).

    The driver provides: `arm` (MockArm), `take_over(stamp_ns, trajectory, received_ns, owner,
    check_friction) -> Takeover` (its checks and the commit, as for the topic),
    `driver_seconds()` (its clock, s since its epoch), `seconds_to_ns(s)`, `lead_s` (how far
    ahead of now a trajectory can take over) and `stop_limits()` ((acceleration, jerk) per joint).
    """

    def __init__(self, driver, monitor_rate: float):
        self.driver = driver
        self.joint_names = driver.arm.joint_names
        self.monitor_period = 1.0 / monitor_rate
        self._lock = threading.Lock()
        self._pending: dict[int, object] = {}  # id(goal message) -> its Takeover, accepted, not yet executing
        self._active: _Active | None = None
        self._unchecked = Bounds.unchecked(len(self.joint_names))  # the server's default tolerances: none

    def callbacks(self) -> dict:
        """The ActionServer's callbacks (the driver makes the server, in a ReentrantCallbackGroup)."""
        return {
            "execute_callback": self._execute,
            "goal_callback": self._on_goal,
            "cancel_callback": lambda _: CancelResponse.ACCEPT,
        }

    # Goal ----------------------------------------------------------------------------------
    def _on_goal(self, goal: FollowJointTrajectory.Goal) -> GoalResponse:
        received_ns = self.driver.now_ns()
        try:
            takeover, monitor = self._check_and_install(goal, received_ns)
        except GoalRefused as refusal:
            self.driver.get_logger().error(f"goal rejected ({refusal.code.name}): {refusal.args[0]}")
            return GoalResponse.REJECT
        except Exception as error:  # noqa: BLE001 - a failed check refuses the goal, the driver goes on
            self.driver.get_logger().error(f"goal rejected (INVALID_GOAL): the checks failed ({error!r})")
            return GoalResponse.REJECT
        with self._lock:
            self._pending[id(goal)] = (takeover, monitor)
        return GoalResponse.ACCEPT

    def _check_and_install(self, goal, received_ns: int):
        """The action's checks, then the driver's; the motion installed. GoalRefused with the code."""
        if goal.multi_dof_trajectory.points or goal.multi_dof_trajectory.joint_names:
            raise GoalRefused(
                FollowError.INVALID_GOAL, "a multi_dof_trajectory: this controller has no multi-DOF joints"
            )
        if goal.component_path_tolerance or goal.component_goal_tolerance:
            raise GoalRefused(FollowError.INVALID_GOAL, "component tolerances: this controller has no multi-DOF joints")
        check_joint_names(list(goal.trajectory.joint_names), self.joint_names)
        path = tolerance_bounds(_entries(goal.path_tolerance), self.joint_names, self._unchecked, "path_tolerance")
        final = tolerance_bounds(_entries(goal.goal_tolerance), self.joint_names, self._unchecked, "goal_tolerance")
        goal_time = goal_time_tolerance_s(duration_to_seconds(goal.goal_time_tolerance), 0.0)
        try:
            trajectory = trajectory_from_msg(goal.trajectory)
        except TrajectoryRejected as rejection:
            raise GoalRefused(FollowError.INVALID_GOAL, str(rejection)) from None
        stamp_ns = time_to_nanoseconds(goal.trajectory.header.stamp)
        if len(trajectory.times):
            check_not_over(stamp_ns * 1e-9, trajectory.duration, received_ns * 1e-9)
        try:
            takeover = self.driver.take_over(stamp_ns, trajectory, received_ns, owner=id(goal))
        except TrajectoryRejected as rejection:
            raise GoalRefused(FollowError.INVALID_GOAL, str(rejection)) from None
        monitor = ExecutionMonitor(
            self.joint_names,
            takeover.takeover_time,
            takeover.takeover_time + takeover.executed.duration,
            path,
            final,
            goal_time,
        )
        return takeover, monitor

    def replaced(self, owner: int | None) -> None:
        """The driver installed a trajectory of `owner` (id of a goal, None: the topic): it preempts any other goal."""
        with self._lock:
            active = self._active
            if active is not None and active.key != owner and active.verdict is None:
                active.verdict = Verdict(FollowError.INVALID_GOAL, PREEMPTED)
                active.done.set()
            for key in [k for k in self._pending if k != owner]:
                self._pending.pop(key)  # accepted, then replaced before it ran: its execute sees it gone

    # The controller cycle --------------------------------------------------------------------
    def on_state(self, t: float, actual_q: np.ndarray, actual_qd: np.ndarray) -> None:
        """The driver's timer, for each state it publishes (t: s on the driver's clock; measured q, qd)."""
        active = self._active
        if active is None or active.verdict is not None:
            return
        desired = active.takeover.interpolant.at(t - active.takeover.takeover_time)
        active.sample = (t, desired, (actual_q, actual_qd))
        verdict = active.monitor.check(t, desired[0], desired[1], actual_q, actual_qd)
        if verdict is not None:
            with self._lock:
                if active.verdict is None:
                    active.verdict = verdict
                    active.done.set()

    # Execution -------------------------------------------------------------------------------
    def _execute(self, goal_handle) -> FollowJointTrajectory.Result:
        key = id(goal_handle.request)
        with self._lock:
            installed = self._pending.pop(key, None)
            if installed is None:  # replaced between its acceptance and now
                active = None
            else:
                active = _Active(key, *installed)
                self._active = active
        if active is None:
            goal_handle.abort()
            return _result(FollowError.INVALID_GOAL, PREEMPTED)
        name = f"goal {bytes(goal_handle.goal_id.uuid).hex()[:8]}"
        self.driver.get_logger().info(
            f"{name} executing: {len(active.takeover.executed.times)} points, {active.takeover.executed.duration:.3f} s"
        )
        last_feedback = 0.0
        while not active.done.wait(timeout=self.monitor_period / 4):
            if goal_handle.is_cancel_requested:
                with self._lock:
                    canceled = active.verdict is None
                    if canceled:
                        active.verdict = Verdict(FollowError.SUCCESSFUL, "canceled")
                if canceled:
                    message = self._stop(key, "canceled")
                    self._finish(active)
                    goal_handle.canceled()
                    self.driver.get_logger().info(f"{name} canceled: {message}")
                    return _result(FollowError.SUCCESSFUL, f"canceled: {message}")
            if time.monotonic() - last_feedback >= self.monitor_period and active.sample is not None:
                goal_handle.publish_feedback(self._feedback(active.sample))
                last_feedback = time.monotonic()
            if not self.driver.context.ok():
                break
        verdict = active.verdict or Verdict(FollowError.INVALID_GOAL, "the driver is shutting down")
        if active.sample is not None:
            goal_handle.publish_feedback(self._feedback(active.sample))
        self._finish(active)
        if verdict.succeeded:
            goal_handle.succeed()
            self.driver.get_logger().info(f"{name} succeeded: {verdict.message}")
            return _result(verdict.code, verdict.message)
        message = verdict.message
        if verdict.message != PREEMPTED:
            message += f"; {self._stop(key, verdict.code.name)}"
        goal_handle.abort()
        self.driver.get_logger().warn(f"{name} aborted ({verdict.code.name}): {message}")
        return _result(verdict.code, message)

    def _finish(self, active: _Active) -> None:
        with self._lock:
            if self._active is active:
                self._active = None

    def _stop(self, owner: int, why: str) -> str:
        """Bring the arm to rest smoothly from its state at the next possible takeover; wait until it is.

        Installed even when the arm is at rest then: it replaces a trajectory that has yet to start.
        """
        driver = self.driver
        acceleration, jerk = driver.stop_limits()
        for attempt in range(5):
            takeover_s = driver.driver_seconds() + driver.lead_s * (1 + attempt)
            q, qd, qdd = driver.arm.sample_at(takeover_s)
            stop = smooth_stop(
                self.joint_names, q, qd, qdd, acceleration, jerk, velocity_limit=driver.arm.velocity_limit
            )
            takeover_ns = driver.seconds_to_ns(takeover_s)
            try:
                driver.take_over(takeover_ns, stop, driver.now_ns(), owner=owner, check_friction=False)
            except TrajectoryRejected as rejection:
                if any(late in str(rejection) for late in ("already over", "past", "keep ahead")):
                    continue  # the arm moved on while the stop was computed: from a later state
                if jerk < 1e4:  # a stop within the driver's limits exists: harder, up to its acceleration limit
                    driver.get_logger().warn(f"the smooth stop ({why}) was refused ({rejection}): a harder one")
                    acceleration, jerk = driver.stop_limits(hardest=True)
                    continue
                driver.get_logger().error(f"the smooth stop ({why}) was refused: {rejection}")
                return f"the smooth stop was refused ({rejection})"
            end_s = takeover_s + stop.duration
            while driver.driver_seconds() < end_s and driver.context.ok():
                time.sleep(0.005)
            peak = float(np.abs(stop.accelerations).max())
            return f"stopped smoothly in {stop.duration:.3f} s (peak {peak:.2f} rad/s^2)"
        return "no stop could be installed ahead of the controller's clock"

    def _feedback(self, sample) -> FollowJointTrajectory.Feedback:
        t, (q, qd, qdd), (aq, aqd) = sample
        feedback = FollowJointTrajectory.Feedback()
        feedback.header.stamp = nanoseconds_to_time(self.driver.seconds_to_ns(t))
        feedback.joint_names = list(self.joint_names)
        elapsed = seconds_to_duration(max(0.0, t - (self._active.takeover.start_time if self._active else t)))
        feedback.desired = JointTrajectoryPoint(
            positions=q.tolist(), velocities=qd.tolist(), accelerations=qdd.tolist(), time_from_start=elapsed
        )
        feedback.actual = JointTrajectoryPoint(positions=list(map(float, aq)), velocities=list(map(float, aqd)))
        feedback.error = JointTrajectoryPoint(
            positions=(q - aq).tolist(), velocities=(qd - aqd).tolist(), time_from_start=elapsed
        )
        return feedback


def _entries(tolerances) -> list[ToleranceEntry]:
    return [ToleranceEntry(t.name, t.position, t.velocity, t.acceleration) for t in tolerances]


def _result(code: FollowError, message: str) -> FollowJointTrajectory.Result:
    return FollowJointTrajectory.Result(error_code=int(code), error_string=message)
