"""A Python client of the suite's actions, in the style of nav2_simple_commander's BasicNavigator.

`TransportClient` owns its rclpy context, node and executor thread: a user's script needs no
rclpy. A task is started without blocking and then polled, as BasicNavigator's:

    client = TransportClient()                        # namespace="/cell1" for a namespaced cell
    client.transport(goal=(0.15, 0.80, 0.20), objects=[cube])   # plan + execute (execute_transport)
    while not client.is_task_complete():
        feedback = client.get_feedback()              # ExecuteTransport.Feedback (or FJT's), or None
    if client.get_result() is TaskResult.SUCCEEDED:
        print(client.result.duration)
    client.close()

- `plan(...)` blocks and returns the planner's answer (PlanTransport.Response);
- `execute(plan or trajectory)` sends a trajectory through the controller's FollowJointTrajectory;
- `transport(...)` sends an ExecuteTransport goal (plan, execute, slips heard);
- `is_task_complete()`, `get_feedback()`, `cancel_task()`, `get_result()` (a TaskResult) and
  `result` (the task's result message) act on the latest task.

`FollowJointTrajectoryClient` is the blocking form of `execute` for code that has a node of its
own (the demo, the collector): `execute(msg)` returns once the controller has answered, with the
goal's outcome; a rejected goal is reported as rejected, not lost.

Poses: positions (m) of the `tray` frame, level (the tray's normal up), turned by `yaw` (rad)
about z, in `frame` ("base" or "base_link"). Objects: tray_transport.model.objects.TransportedObject.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import threading
import time
from collections.abc import Sequence

import rclpy
from action_msgs.msg import GoalStatus
from control_msgs.action import FollowJointTrajectory
from geometry_msgs.msg import PoseStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from trajectory_msgs.msg import JointTrajectory
from tray_transport_interfaces.action import ExecuteTransport
from tray_transport_interfaces.srv import PlanTransport

from tray_transport.model.objects import TransportedObject
from tray_transport.model.trajectory import JointTrajectoryData
from tray_transport.ros.action_client import ThreadSafeActionClient
from tray_transport.ros.conversions import (
    nanoseconds_to_time,
    time_to_nanoseconds,
    trajectory_to_msg,
    transport_object_to_msg,
)
from tray_transport.ros.qos import DETECTOR_EXECUTIONS_TOPIC
from tray_transport.ros.spin_thread import SpinThread

FOLLOW_JOINT_TRAJECTORY = "scaled_joint_trajectory_controller/follow_joint_trajectory"
EXECUTE_TRANSPORT = "execute_transport"
PLAN_TRANSPORT = "plan_transport"


class TaskResult(enum.Enum):
    """How the latest task ended (nav2_simple_commander's TaskResult)."""

    UNKNOWN = 0
    SUCCEEDED = 1
    CANCELED = 2
    FAILED = 3


def _task_result(status: int) -> TaskResult:
    return {
        GoalStatus.STATUS_SUCCEEDED: TaskResult.SUCCEEDED,
        GoalStatus.STATUS_CANCELED: TaskResult.CANCELED,
        GoalStatus.STATUS_ABORTED: TaskResult.FAILED,
    }.get(status, TaskResult.UNKNOWN)


def _wait(future, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while not future.done():
        if time.monotonic() > deadline:
            raise TimeoutError(f"no {what} within {timeout} s")
        time.sleep(0.005)
    return future.result()


@dataclasses.dataclass
class Execution:
    """A FollowJointTrajectory goal's outcome: accepted or not, the final status and the controller's result."""

    accepted: bool
    status: int = GoalStatus.STATUS_UNKNOWN
    error_code: int = 0
    error_string: str = ""
    start_ns: int = 0  # the trajectory's header.stamp as sent (ns, ROS time)

    @property
    def succeeded(self) -> bool:
        return self.status == GoalStatus.STATUS_SUCCEEDED


class ExecutionRefused(RuntimeError):
    """The controller rejected or aborted a trajectory."""


class FollowJointTrajectoryClient:
    """The controller's FollowJointTrajectory on `node` (spun elsewhere); `action`: relative to the node's namespace."""

    def __init__(self, node: Node, action: str = FOLLOW_JOINT_TRAJECTORY):
        self.node = node
        self.action = ThreadSafeActionClient(node, FollowJointTrajectory, action)

    def wait_for_server(self, timeout: float = 30.0) -> None:
        if not self.action.wait_for_server(timeout_sec=timeout):
            raise TimeoutError(f"no {self.node.resolve_topic_name(self.action._action_name)} within {timeout} s")

    def send(self, msg: JointTrajectory, timeout: float = 30.0):
        """Send `msg` as it is; the goal handle (accepted or not), once the controller has answered."""
        self.wait_for_server(timeout)
        return _wait(self.action.send_goal_async(FollowJointTrajectory.Goal(trajectory=msg)), timeout, "goal response")

    def execute(self, msg: JointTrajectory, timeout: float = 30.0, refused_raises: bool = True) -> Execution:
        """Send `msg` and wait for the controller's result (its duration plus `timeout` s at most).

        refused_raises: ExecutionRefused when the goal is rejected or ends other than SUCCEEDED.
        """
        handle = self.send(msg, timeout)
        start_ns = time_to_nanoseconds(msg.header.stamp)
        if not handle.accepted:
            if refused_raises:
                raise ExecutionRefused("the controller rejected the trajectory (its log says why)")
            return Execution(False, GoalStatus.STATUS_UNKNOWN, start_ns=start_ns)
        duration = msg.points[-1].time_from_start.sec + msg.points[-1].time_from_start.nanosec * 1e-9
        lead = max(0.0, (start_ns - self.node.get_clock().now().nanoseconds) * 1e-9)
        answer = _wait(handle.get_result_async(), lead + duration + timeout, "controller result")
        execution = Execution(True, answer.status, answer.result.error_code, answer.result.error_string, start_ns)
        if refused_raises and not execution.succeeded:
            raise ExecutionRefused(
                f"the controller ended the trajectory with status {answer.status}, error {answer.result.error_code}: "
                f"{answer.result.error_string}"
            )
        return execution


def tray_pose(position: Sequence[float], yaw: float = 0.0, frame: str = "base") -> PoseStamped:
    """A level tray pose at `position` (m), turned by `yaw` (rad) about z, in `frame`."""
    pose = PoseStamped()
    pose.header.frame_id = frame
    pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = (float(c) for c in position)
    pose.pose.orientation.z, pose.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    return pose


class TransportClient:
    """plan / execute / transport the suite's way, without rclpy in the caller's script (see the module)."""

    def __init__(self, namespace: str = "", node_name: str = "transport_client", server_timeout: float = 60.0):
        self._context = rclpy.Context()
        rclpy.init(context=self._context)
        self.node = rclpy.create_node(node_name, namespace=namespace, context=self._context)
        executor = SingleThreadedExecutor(context=self._context)
        executor.add_node(self.node)
        self._spin = SpinThread(executor, "transport client")
        self.server_timeout = server_timeout
        self._planner = self.node.create_client(PlanTransport, PLAN_TRANSPORT)
        self._transport = ThreadSafeActionClient(self.node, ExecuteTransport, EXECUTE_TRANSPORT)
        self._controller = ThreadSafeActionClient(self.node, FollowJointTrajectory, FOLLOW_JOINT_TRAJECTORY)
        # The action publishes a goal's trajectory nowhere: an accepted one is announced to the slip detector.
        self._announce = self.node.create_publisher(
            JointTrajectory, DETECTOR_EXECUTIONS_TOPIC, QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        )
        self._lock = threading.Lock()
        self._handle = None  # the latest task's goal handle
        self._result_future = None
        self._feedback = None
        self._status = GoalStatus.STATUS_UNKNOWN
        self.result = None  # the latest task's result message (ExecuteTransport.Result or FJT's), once complete

    # Tasks ------------------------------------------------------------------------------------
    def plan(
        self,
        goal: Sequence[float],
        start: Sequence[float] | None = None,
        objects: Sequence[TransportedObject] = (),
        friction_model: str = "coulomb",
        duration: float = 0.0,
        max_planning_time: float = 0.0,
        yaw: float = 0.0,
        frame: str = "base",
        timeout: float = 300.0,
    ) -> PlanTransport.Response:
        """Plan from `start` (None: the arm's current state) to `goal`; blocks; the planner's answer."""
        if not self._planner.wait_for_service(timeout_sec=self.server_timeout):
            raise TimeoutError(f"{self._planner.srv_name} is not available: is the planner running?")
        request = PlanTransport.Request(**self._task_fields(goal, start, objects, friction_model, duration, yaw, frame))
        request.max_planning_time = float(max_planning_time)
        return _wait(self._planner.call_async(request), timeout, "plan")

    def execute(self, trajectory, start_in: float = 0.5) -> bool:
        """Execute a plan (PlanTransport.Response), a JointTrajectory or a JointTrajectoryData, stamped
        `start_in` s ahead, through the controller's FollowJointTrajectory; True if the controller accepted it."""
        if isinstance(trajectory, PlanTransport.Response):
            trajectory = trajectory.trajectory
        msg = trajectory_to_msg(trajectory) if isinstance(trajectory, JointTrajectoryData) else trajectory
        self._wait_for_server(self._controller)  # stamped after discovery: `start_in` is for the goal's trip
        msg.header.stamp = nanoseconds_to_time(self.node.get_clock().now().nanoseconds + int(start_in * 1e9))
        accepted = self._send(self._controller, FollowJointTrajectory.Goal(trajectory=msg))
        if accepted:
            self._announce.publish(msg)
        return accepted

    def transport(
        self,
        goal: Sequence[float],
        start: Sequence[float] | None = None,
        objects: Sequence[TransportedObject] = (),
        friction_model: str = "coulomb",
        duration: float = 0.0,
        max_planning_time: float = 0.0,
        yaw: float = 0.0,
        frame: str = "base",
    ) -> bool:
        """Plan and execute a transport (execute_transport) from `start` (None: where the arm is) to `goal`;
        True if the goal was accepted. Poll is_task_complete(), then get_result() and `result`."""
        fields = self._task_fields(goal, start, objects, friction_model, duration, yaw, frame)
        return self._send(self._transport, ExecuteTransport.Goal(max_planning_time=float(max_planning_time), **fields))

    def is_task_complete(self, timeout: float = 0.1) -> bool:
        """True once the latest task has ended (or none was accepted); waits up to `timeout` s for it."""
        with self._lock:
            future = self._result_future
        if future is None:
            return True
        deadline = time.monotonic() + timeout
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.005)
        if not future.done():
            return False
        answer = future.result()
        with self._lock:
            self._status, self.result = answer.status, answer.result
        return True

    def get_feedback(self):
        """The latest feedback of the running task (ExecuteTransport.Feedback or FollowJointTrajectory's), or None."""
        with self._lock:
            return self._feedback

    def cancel_task(self, timeout: float = 30.0) -> None:
        """Ask the latest task to stop (a transport while planning abandons its plan; the arm stops smoothly)."""
        with self._lock:
            handle = self._handle
        if handle is not None and handle.accepted:
            _wait(handle.cancel_goal_async(), timeout, "cancel response")

    def get_result(self) -> TaskResult:
        """How the latest task ended (UNKNOWN while it runs or when it was rejected)."""
        with self._lock:
            return _task_result(self._status)

    def close(self) -> None:
        """Stop the node and its executor; the client cannot be used after."""
        if self._spin.stop():
            self._transport.destroy()
            self._controller.destroy()
            self.node.destroy_node()
        rclpy.try_shutdown(context=self._context)

    def __enter__(self) -> TransportClient:
        return self

    def __exit__(self, *_) -> None:
        self.close()

    # Helpers ----------------------------------------------------------------------------------
    def _wait_for_server(self, client: ThreadSafeActionClient) -> None:
        if not client.wait_for_server(timeout_sec=self.server_timeout):
            raise TimeoutError(f"the action {client._action_name} is not available")

    def _send(self, client: ThreadSafeActionClient, goal) -> bool:
        self._wait_for_server(client)
        with self._lock:
            self._feedback, self._status, self.result = None, GoalStatus.STATUS_UNKNOWN, None
            self._handle = self._result_future = None
        handle = _wait(client.send_goal_async(goal, feedback_callback=self._on_feedback), 60.0, "goal response")
        with self._lock:
            self._handle = handle
            self._result_future = handle.get_result_async() if handle.accepted else None
        return handle.accepted

    def _on_feedback(self, message) -> None:
        with self._lock:
            self._feedback = message.feedback

    @staticmethod
    def _task_fields(goal, start, objects, friction_model, duration, yaw, frame) -> dict:
        fields = {
            "goal": tray_pose(goal, yaw, frame),
            "objects": [transport_object_to_msg(o) for o in objects],
            "friction_model": friction_model,
            "duration": float(duration),
            "start_from_current_state": start is None,
        }
        if start is not None:
            fields["start"] = tray_pose(start, yaw, frame)
        return fields


__all__ = [
    "Execution",
    "ExecutionRefused",
    "FollowJointTrajectoryClient",
    "TaskResult",
    "TransportClient",
    "tray_pose",
]
