"""transport_executor_node: serves execute_transport (tray_transport_interfaces/action/ExecuteTransport).

One goal is one transport: it is checked (OUTCOME_INVALID_GOAL), the arm must be at rest at
its start (OUTCOME_START_MISMATCH, checked before planning and again before sending), it is
planned by plan_transport (PHASE_PLANNING; OUTCOME_PLANNING_FAILED), its objects are announced
on the latched tray_objects topic (TrayObjects; reliable, transient local, depth 1: the slip
detector attributes what it hears to them), and the plan is sent through the controller's
FollowJointTrajectory action, stamped `start_lead` s ahead (PHASE_STARTING;
OUTCOME_CONTROLLER_REJECTED when the controller refuses it, OUTCOME_EXECUTION_ABORTED with the
controller's error code when it aborts). While it runs (PHASE_EXECUTING) and for `slip_latency`
s after its end (PHASE_SETTLING) the slip onsets heard on slip_events inside the trajectory's
time window are collected; the result lists them. Feedback at `feedback_rate`.

Cancel: while planning, the wait is canceled and the plan abandoned when it comes (the planner's
service cannot be interrupted: it finishes its plan, which is discarded; nothing moves); once
sent, the FollowJointTrajectory goal is canceled (the controller stops the arm smoothly) and the
result comes when the controller's does. One goal at a time: a new goal preempts the running
one, which is canceled as above.

The friction model used is the one PlanTransport's response names, with its version (0 for
"none" and "coulomb"; empty where the planner refused the request).

Names are relative, resolved in the node's namespace. Parameters: TransportExecutorSettings
(config/transport_executor.yaml, keyed /**).
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time

import numpy as np
from action_msgs.msg import GoalStatus
from control_msgs.action import FollowJointTrajectory
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory
from tray_transport_interfaces.action import ExecuteTransport
from tray_transport_interfaces.msg import SlipEvent, TrayObjects
from tray_transport_interfaces.srv import PlanTransport

from tray_transport.model.robot import TrayRobot
from tray_transport.model.trajectory_following import FollowError
from tray_transport.planning.request import RequestError, pose_from_position_quaternion
from tray_transport.planning.transport_execution import (
    Outcome,
    Phase,
    check_goal,
    fraction_done,
    slips_in_window,
    start_mismatch,
)
from tray_transport.ros.action_client import ThreadSafeActionClient
from tray_transport.ros.conversions import (
    duration_to_seconds,
    nanoseconds_to_time,
    time_to_nanoseconds,
    transport_object_from_msg,
)
from tray_transport.ros.draining import create_draining_subscription
from tray_transport.ros.parameters import FIXED_AT_START, SettingsParameters, setting
from tray_transport.ros.qos import LATCHED, SLIP_EVENTS_TOPIC
from tray_transport.ros.runner import run_node

AT_START = FIXED_AT_START

JOINT_STATE_WAIT = 5.0  # s a goal waits for a recent joint state before it is refused as START_MISMATCH


@dataclasses.dataclass
class TransportExecutorSettings:
    """transport_executor's parameters (config/transport_executor.yaml overrides the defaults)."""

    robot_config: str = setting(
        "", "Robot config YAML; empty: the package's ur5e.yaml", read_only=f"{AT_START} (the robot model is built)"
    )
    plan_service: str = setting(
        "plan_transport", "The planner's service (relative)", read_only=f"{AT_START} (the client is made)"
    )
    follow_joint_trajectory_action: str = setting(
        "scaled_joint_trajectory_controller/follow_joint_trajectory",
        "The controller's FollowJointTrajectory action, as ur_robot_driver (relative)",
        read_only=f"{AT_START} (the client is made)",
    )
    detector_executions_topic: str = setting(
        "slip_detector/executions",  # qos.DETECTOR_EXECUTIONS_TOPIC, as a literal the node-name checks can read
        "Where each accepted trajectory is announced to the slip detector (the action publishes it nowhere)",
        read_only=f"{AT_START} (the publisher is made)",
    )
    joint_states_topic: str = setting(
        "joint_states", "Joint state topic (relative)", read_only=f"{AT_START} (the subscription is made)"
    )
    start_lead: float = setting(
        0.5,
        "A trajectory is stamped to start this long after it is sent (the driver refuses one that arrives late)",
        unit="s",
        low=0.05,
        high=10.0,
    )
    start_position_tolerance: float = setting(
        0.002, "At the start pose: the tray's origin within this distance", unit="m", low=1e-6, high=0.1
    )
    start_angle_tolerance: float = setting(
        0.01, "At the start pose: the tray's orientation within this angle", unit="rad", low=1e-6, high=0.5
    )
    rest_velocity: float = setting(1e-3, "At rest: every joint slower than this", unit="rad/s", low=0.0, high=1.0)
    joint_state_timeout: float = setting(
        1.0, "A joint state older than this (wall time) counts as none", unit="s", low=0.01, high=60.0
    )
    slip_latency: float = setting(
        0.5,
        "After the trajectory's end, slips are collected for this long (the slip detector's latency)",
        unit="s",
        low=0.0,
        high=10.0,
    )
    planning_timeout: float = setting(
        120.0, "No answer from the planner within this: OUTCOME_TIMED_OUT", unit="s", low=1.0, high=3600.0
    )
    controller_timeout: float = setting(
        30.0,
        "No result from the controller this long after the trajectory's end: OUTCOME_TIMED_OUT",
        unit="s",
        low=1.0,
        high=600.0,
    )
    feedback_rate: float = setting(10.0, "Feedback rate", unit="Hz", low=0.5, high=100.0)


class _Canceled(Exception):
    pass


class TransportExecutor(Node):
    def __init__(self, **node_options):
        super().__init__("transport_executor", **node_options)
        self.parameters = SettingsParameters(self, TransportExecutorSettings)
        settings = self.parameters.settings
        self.robot = TrayRobot.from_config_file(settings.robot_config) if settings.robot_config else TrayRobot()
        self._lock = threading.Lock()
        self._state_raw: bytes | None = None
        self._state_received = -math.inf
        self._slips: list[tuple[int, SlipEvent]] = []  # (onset ns, event) heard, pruned per goal
        self._running: object | None = None  # the goal handle being executed
        self._goal_done = threading.Condition(self._lock)

        inputs = MutuallyExclusiveCallbackGroup()
        create_draining_subscription(
            self,
            JointState,
            settings.joint_states_topic,
            self._on_joint_state,
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE),
            raw=True,
            callback_group=inputs,
        )
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.create_subscription(SlipEvent, SLIP_EVENTS_TOPIC, self._on_slip, reliable, callback_group=inputs)
        self._objects_pub = self.create_publisher(
            TrayObjects,
            "tray_objects",
            LATCHED,
        )
        self._executions_pub = self.create_publisher(
            JointTrajectory,
            settings.detector_executions_topic,
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE),
        )
        clients = ReentrantCallbackGroup()
        self._planner = self.create_client(PlanTransport, settings.plan_service, callback_group=clients)
        self._controller = ThreadSafeActionClient(
            self, FollowJointTrajectory, settings.follow_joint_trajectory_action, callback_group=clients
        )
        self._server = ActionServer(
            self,
            ExecuteTransport,
            "execute_transport",
            execute_callback=self._execute,
            goal_callback=lambda _: GoalResponse.ACCEPT,
            handle_accepted_callback=self._on_accepted,
            cancel_callback=lambda _: CancelResponse.ACCEPT,
            callback_group=ReentrantCallbackGroup(),
        )
        self.get_logger().info(
            f"transport executor up: serving {self.resolve_topic_name('execute_transport')}, planning with "
            f"{self._planner.srv_name}, executing on {self.resolve_topic_name(settings.follow_joint_trajectory_action)}"
        )

    # Inputs -----------------------------------------------------------------------------------
    def _on_joint_state(self, raw: bytes) -> None:
        self._state_raw, self._state_received = raw, time.monotonic()

    def _joint_state(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(q, qd) in the robot's joint order from the latest joint state, or None if none is recent."""
        raw = self._state_raw
        if raw is None or time.monotonic() - self._state_received > self.parameters.settings.joint_state_timeout:
            return None
        msg = deserialize_message(raw, JointState)
        names = list(msg.name)
        try:
            index = [names.index(name) for name in self.robot.joint_names]
        except ValueError:
            return None
        q = np.asarray(msg.position, dtype=float)[index]
        qd = np.asarray(msg.velocity, dtype=float)[index] if len(msg.velocity) == len(names) else np.zeros(len(q))
        return q, qd

    def _on_slip(self, event: SlipEvent) -> None:
        with self._lock:
            self._slips.append((time_to_nanoseconds(event.onset_time), event))
            del self._slips[:-10_000]

    # Goals ------------------------------------------------------------------------------------
    def _on_accepted(self, goal_handle) -> None:
        """One transport at a time: a new goal asks the running one to stop (as a cancel), then runs."""
        with self._lock:
            running = self._running
        if running is not None and running.is_active:
            self.get_logger().warn("a new transport goal preempts the running one")
            running.preempted = True
        goal_handle.execute()

    def _execute(self, goal_handle) -> ExecuteTransport.Result:
        goal_handle.preempted = False
        with self._lock:
            previous = self._running
            self._running = goal_handle
        if previous is not None:
            deadline = time.monotonic() + 60.0
            while previous.is_active and time.monotonic() < deadline:
                time.sleep(0.01)
        started = time.monotonic()
        result = ExecuteTransport.Result()
        try:
            outcome, message = self._transport(goal_handle, started, result)
        except _Canceled as canceled:
            outcome, message = Outcome.CANCELED, str(canceled)
        except Exception as error:  # noqa: BLE001 - a failed goal is reported, the node goes on
            self.get_logger().error(f"transport failed: {error!r}")
            outcome, message = Outcome.EXECUTION_ABORTED, f"the executor failed: {error!r}"
        result.outcome, result.message = int(outcome), message
        result.success = outcome is Outcome.SUCCEEDED
        with self._lock:
            if self._running is goal_handle:
                self._running = None
        if result.success:  # (rclpy: one severity per call site)
            self.get_logger().info(f"transport SUCCEEDED: {message}")
        else:
            self.get_logger().warn(f"transport {Outcome(outcome).name}: {message}")
        if outcome is Outcome.CANCELED and goal_handle.is_cancel_requested:
            goal_handle.canceled()
        elif result.success:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        return result

    def _stop_asked(self, goal_handle) -> bool:
        return goal_handle.is_cancel_requested or goal_handle.preempted or not self.context.ok()

    def _feedback(self, goal_handle, started: float, phase: Phase, fraction: float, slips: int) -> None:
        feedback = ExecuteTransport.Feedback(
            phase=int(phase), elapsed=time.monotonic() - started, fraction_done=float(fraction), slips_heard=slips
        )
        goal_handle.publish_feedback(feedback)

    def _transport(self, goal_handle, started: float, result) -> tuple[Outcome, str]:
        goal = goal_handle.request
        settings = self.parameters.settings
        period = 1.0 / settings.feedback_rate

        # The goal's fields --------------------------------------------------------------------
        try:
            objects = [transport_object_from_msg(o) for o in goal.objects]
            start_frame = None if goal.start_from_current_state else goal.start.header.frame_id
            check_goal(
                self.robot, goal.goal.header.frame_id, start_frame, objects, goal.duration, goal.max_planning_time
            )
            start_pose = None
            if not goal.start_from_current_state:
                p, o = goal.start.pose.position, goal.start.pose.orientation
                start_pose = pose_from_position_quaternion((p.x, p.y, p.z), (o.x, o.y, o.z, o.w), "start")
            p, o = goal.goal.pose.position, goal.goal.pose.orientation
            pose_from_position_quaternion((p.x, p.y, p.z), (o.x, o.y, o.z, o.w), "goal")
        except RequestError as error:
            return Outcome.INVALID_GOAL, str(error)
        mismatch = self._start_mismatch(start_pose, start_frame)
        if mismatch:
            return Outcome.START_MISMATCH, mismatch

        # Planning -----------------------------------------------------------------------------
        self._feedback(goal_handle, started, Phase.PLANNING, 0.0, 0)
        if not self._planner.wait_for_service(timeout_sec=min(10.0, settings.planning_timeout)):
            return Outcome.TIMED_OUT, f"{self._planner.srv_name} is not available: is the planner running?"
        request = PlanTransport.Request(
            start=goal.start,
            start_from_current_state=goal.start_from_current_state,
            goal=goal.goal,
            objects=goal.objects,
            friction_model=goal.friction_model,
            duration=goal.duration,
            max_planning_time=goal.max_planning_time,
        )
        future = self._planner.call_async(request)
        deadline = time.monotonic() + settings.planning_timeout
        while not future.done():
            if self._stop_asked(goal_handle):
                future.cancel()
                raise _Canceled(
                    "canceled while planning: the plan is abandoned (the planner's service cannot be "
                    "interrupted: it finishes the plan, which is discarded); nothing moved"
                )
            if time.monotonic() > deadline:
                future.cancel()
                return Outcome.TIMED_OUT, f"no plan within planning_timeout {settings.planning_timeout:g} s"
            self._feedback(goal_handle, started, Phase.PLANNING, 0.0, 0)
            time.sleep(min(period, 0.05))
        plan = future.result()
        result.planning_time, result.time_optimal = plan.planning_time, plan.time_optimal
        result.friction_model_name = plan.friction_model_name
        result.friction_model_version = plan.friction_model_version
        if not plan.success:
            return Outcome.PLANNING_FAILED, plan.message
        result.duration, result.min_friction_margin = plan.duration, plan.min_friction_margin
        if self._stop_asked(goal_handle):
            raise _Canceled("canceled after planning: the plan is discarded; nothing moved")
        mismatch = self._start_mismatch(start_pose, start_frame)
        if mismatch:
            return Outcome.START_MISMATCH, f"after planning: {mismatch}"

        # Execution ----------------------------------------------------------------------------
        tray = TrayObjects(objects=list(goal.objects))
        tray.header.stamp, tray.header.frame_id = self.get_clock().now().to_msg(), "tray"
        self._objects_pub.publish(tray)
        if not self._controller.wait_for_server(timeout_sec=10.0):
            return Outcome.TIMED_OUT, "the controller's FollowJointTrajectory action is not available"
        # Stamped once the server is there: the lead is for the goal's trip, not for discovery.
        trajectory = plan.trajectory
        start_ns = self.get_clock().now().nanoseconds + int(settings.start_lead * 1e9)
        trajectory.header.stamp = nanoseconds_to_time(start_ns)
        result.trajectory = trajectory
        duration = duration_to_seconds(trajectory.points[-1].time_from_start) if trajectory.points else 0.0
        end_ns = start_ns + int(duration * 1e9)
        self._feedback(goal_handle, started, Phase.STARTING, 0.0, 0)
        sent = self._controller.send_goal_async(FollowJointTrajectory.Goal(trajectory=trajectory))
        deadline = time.monotonic() + settings.controller_timeout
        while not sent.done():
            if time.monotonic() > deadline:
                return Outcome.TIMED_OUT, "the controller did not answer the goal"
            time.sleep(0.005)
        handle = sent.result()
        if not handle.accepted:
            return (
                Outcome.CONTROLLER_REJECTED,
                "the controller rejected the trajectory (its log says why: 'goal rejected (<code>): ...'); "
                "nothing moved",
            )
        self._executions_pub.publish(trajectory)  # the detector listens to it as to the controller's topic
        answer = handle.get_result_async()
        cancel_sent = False
        window_end_ns = end_ns + int(settings.slip_latency * 1e9)
        deadline = time.monotonic() + settings.start_lead + duration + settings.controller_timeout
        while True:
            now_ns = self.get_clock().now().nanoseconds
            if self._stop_asked(goal_handle) and not cancel_sent:
                handle.cancel_goal_async()
                cancel_sent = True
            settled = now_ns >= window_end_ns
            if answer.done() and (settled or cancel_sent or answer.result().status != GoalStatus.STATUS_SUCCEEDED):
                break
            if time.monotonic() > deadline:
                handle.cancel_goal_async()
                return (
                    Outcome.TIMED_OUT,
                    f"no result from the controller {settings.controller_timeout:g} s after the end",
                )
            with self._lock:
                heard = len(slips_in_window(self._slips, start_ns, min(now_ns, window_end_ns)))
            phase = Phase.STARTING if now_ns < start_ns else Phase.EXECUTING if now_ns < end_ns else Phase.SETTLING
            self._feedback(goal_handle, started, phase, fraction_done(now_ns, start_ns, duration), heard)
            time.sleep(min(period, 0.02))
        controller = answer.result()
        with self._lock:
            result.slips = slips_in_window(self._slips, start_ns, window_end_ns)
            self._slips = [(t, e) for t, e in self._slips if t > window_end_ns - int(60e9)]
        result.controller_error_code = controller.result.error_code
        self._feedback(goal_handle, started, Phase.SETTLING, 1.0, len(result.slips))
        if controller.status == GoalStatus.STATUS_CANCELED:
            raise _Canceled(f"canceled while executing: {controller.result.error_string}")
        if controller.status != GoalStatus.STATUS_SUCCEEDED:
            code = (
                FollowError(controller.result.error_code) if controller.result.error_code in set(FollowError) else None
            )
            return (
                Outcome.EXECUTION_ABORTED,
                f"the controller aborted ({code.name if code else controller.result.error_code}): "
                f"{controller.result.error_string}",
            )
        return Outcome.SUCCEEDED, f"{plan.message}; executed, {len(result.slips)} slips heard"

    def _start_mismatch(self, start_pose, start_frame) -> str | None:
        state = self._joint_state()
        deadline = time.monotonic() + JOINT_STATE_WAIT
        while state is None and time.monotonic() < deadline:  # just started, or a state delayed by load
            time.sleep(0.02)
            state = self._joint_state()
        if state is None:
            return (
                f"no recent {self.resolve_topic_name(self.parameters.settings.joint_states_topic)}: is the driver up?"
            )
        s = self.parameters.settings
        return start_mismatch(
            self.robot,
            *state,
            start_pose,
            start_frame or "base",
            s.start_position_tolerance,
            s.start_angle_tolerance,
            s.rest_velocity,
        )

    def destroy_node(self):
        self._server.destroy()
        self._controller.destroy()
        return super().destroy_node()


def main(args=None):
    run_node(TransportExecutor, args, make_executor=lambda: MultiThreadedExecutor(num_threads=4))


if __name__ == "__main__":
    main()
