"""A blocking client of the ur_robot_driver topic interface (the real driver or the mock).

Library-style, like nav2_simple_commander: plain methods that block, for the command-line
tool, data collection and tests. The caller owns the node and spins it (for example with
`spin_in_background`). With `follow_joint_trajectory` (the controller's action name) the
motions go through control_msgs/action/FollowJointTrajectory instead of the topic: `send`
raises ExecutionRefused when the controller rejects the trajectory, and `move_to` when it does
not end it SUCCEEDED, so a refused motion is seen as refused rather than lost.
Names are relative, as the driver's: a client node in namespace /cell1
talks to /cell1/joint_states and /cell1/scaled_joint_trajectory_controller/joint_trajectory.
"""

from __future__ import annotations

import threading
import time
import weakref
from collections import deque

import numpy as np
from action_msgs.msg import GoalStatus
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from tray_transport.model.description import UR_JOINT_NAMES
from tray_transport.model.trajectory import JointTrajectoryData, minimum_jerk
from tray_transport.ros.conversions import nanoseconds_to_time, time_to_nanoseconds, trajectory_to_msg
from tray_transport.ros.draining import create_draining_subscription
from tray_transport.ros.transport_client import ExecutionRefused, FollowJointTrajectoryClient


class JointStateRecord:
    """The latest joint states received (up to `keep`), in arrival order: stamps (ns), positions, velocities."""

    def __init__(self, joint_names=UR_JOINT_NAMES, keep: int = 30_000):
        self.joint_names = tuple(joint_names)
        self.stamps_ns: deque[int] = deque(maxlen=keep)  # 60 s at 500 Hz
        self.positions: deque[np.ndarray] = deque(maxlen=keep)
        self.velocities: deque[np.ndarray] = deque(maxlen=keep)
        self._lock = threading.Lock()

    def add(self, msg: JointState) -> None:
        index = [list(msg.name).index(name) for name in self.joint_names]  # map by name
        with self._lock:
            self.stamps_ns.append(time_to_nanoseconds(msg.header.stamp))
            self.positions.append(np.asarray(msg.position, dtype=float)[index])
            self.velocities.append(
                np.asarray(msg.velocity, dtype=float)[index] if len(msg.velocity) else np.zeros(len(index))
            )

    def between(self, start_ns: int, end_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(stamps_ns, positions, velocities) of the states stamped in [start_ns, end_ns]."""
        with self._lock:
            stamps = np.array(self.stamps_ns, dtype=np.int64)
            keep = (stamps >= start_ns) & (stamps <= end_ns)
            return stamps[keep], np.array(self.positions)[keep], np.array(self.velocities)[keep]

    def latest(self) -> tuple[int, np.ndarray] | None:
        with self._lock:
            if not self.stamps_ns:
                return None
            return self.stamps_ns[-1], self.positions[-1].copy()


class DriverClient:
    """The driver's topic interface. `keep_history` records every joint state (`record`); without
    it only the latest is kept, undecoded until asked for (cheap at the fast mode's rates)."""

    def __init__(
        self,
        node: Node,
        joint_states_topic: str = "joint_states",
        trajectory_topic: str = "scaled_joint_trajectory_controller/joint_trajectory",
        joint_names=UR_JOINT_NAMES,
        keep_history: bool = True,
        follow_joint_trajectory: str | None = None,
        goal_attempts: int = 1,
    ):
        """goal_attempts: how often a goal the controller refuses is sent again, stamped with twice the
        lead each time (see send_goal_ahead); 1 sends it once."""
        if goal_attempts < 1:
            raise ValueError(f"goal_attempts must be >= 1, got {goal_attempts}")
        self.node, self.joint_states_topic = node, joint_states_topic
        self.goal_attempts = goal_attempts
        self.record = JointStateRecord(joint_names)
        self._latest_raw: bytes | None = None
        self._raw_listeners: list = []
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        # 2 s at 500 Hz queued: a listener that records every state loses none while it lags.
        states_qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        if keep_history:
            create_draining_subscription(node, JointState, joint_states_topic, self.record.add, states_qos)
        else:
            create_draining_subscription(node, JointState, joint_states_topic, self._keep_latest, states_qos, raw=True)
        self._trajectory_pub = node.create_publisher(JointTrajectory, trajectory_topic, reliable)
        self._action = (
            None if follow_joint_trajectory is None else FollowJointTrajectoryClient(node, follow_joint_trajectory)
        )
        self._last_goal = None  # the latest FollowJointTrajectory goal handle sent by `send`

    def add_raw_listener(self, listener) -> None:
        """Also hand every joint state, as received (CDR bytes), to `listener` (needs keep_history=False)."""
        self._raw_listeners.append(listener)

    def _keep_latest(self, raw: bytes) -> None:
        self._latest_raw = raw
        for listener in self._raw_listeners:
            listener(raw)

    def _latest_positions(self) -> np.ndarray | None:
        if self._latest_raw is not None:
            self.record.add(deserialize_message(self._latest_raw, JointState))
        latest = self.record.latest()
        return None if latest is None else latest[1]

    def wait_for_joint_state(self, timeout: float = 10.0) -> np.ndarray:
        """The latest joint positions (rad); raises TimeoutError if none arrive in time."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            positions = self._latest_positions()
            if positions is not None:
                return positions
            time.sleep(0.01)
        topic = self.node.resolve_topic_name(self.joint_states_topic)
        raise TimeoutError(f"no {topic} within {timeout} s: is the driver running?")

    def wait_for_trajectory_subscriber(self, timeout: float = 10.0) -> None:
        deadline = time.monotonic() + timeout
        while self._trajectory_pub.get_subscription_count() == 0:
            if time.monotonic() > deadline:
                raise TimeoutError("nobody subscribes to the trajectory topic: is the driver running?")
            time.sleep(0.01)

    def send(self, trajectory: JointTrajectoryData, start_in: float = 0.3) -> int:
        """Send `trajectory` stamped to start `start_in` s from now; returns the start time (ns).

        Through the action: once the controller has accepted it (ExecutionRefused if it rejects it).
        """
        if self._action is not None:
            return self.send_goal_ahead(trajectory_to_msg(trajectory), start_in)
        start_ns = self.node.get_clock().now().nanoseconds + int(start_in * 1e9)
        msg = trajectory_to_msg(trajectory, nanoseconds_to_time(start_ns))
        self.wait_for_trajectory_subscriber()
        self.publish(msg)
        return start_ns

    @property
    def last_goal(self):
        """The goal handle of the latest goal the controller accepted (None before any)."""
        return self._last_goal

    def send_goal_ahead(self, msg: JointTrajectory, start_in: float) -> int:
        """Stamp `msg` to start `start_in` s from now and send it as a goal; the start time (ns).

        Stamped once the action server is found (the lead is for the goal's trip, not for
        discovery). The driver refuses a goal that arrives after its start, and on a loaded machine
        (or at the fast mode's rates, where 0.5 s of simulated time is 50 ms of wall time) one can:
        a refused goal, which moved nothing, is stamped again with twice the lead and resent, up
        to `goal_attempts` in all. An unsafe trajectory is refused every time, whatever its stamp:
        ExecutionRefused after the last attempt.
        """
        self._action.wait_for_server()
        for attempt in range(self.goal_attempts):
            lead = start_in * 2**attempt
            start_ns = self.node.get_clock().now().nanoseconds + int(lead * 1e9)
            msg.header.stamp = nanoseconds_to_time(start_ns)
            handle = self._action.send(msg)
            if handle.accepted:
                self._last_goal = handle
                return start_ns
            if attempt + 1 < self.goal_attempts:
                self.node.get_logger().warn(
                    f"the controller refused the trajectory stamped {lead:g} s ahead; resending it {2 * lead:g} s ahead"
                )
        raise ExecutionRefused(
            f"the controller rejected the trajectory {self.goal_attempts} time(s) (its log says why)"
        )

    def send_goal(self, msg: JointTrajectory):
        """Send `msg` as a FollowJointTrajectory goal (needs follow_joint_trajectory); its accepted goal handle.

        ExecutionRefused if the controller rejects it.
        """
        handle = self._action.send(msg)
        if not handle.accepted:
            raise ExecutionRefused("the controller rejected the trajectory (its log says why)")
        self._last_goal = handle
        return handle

    def wait_for_result(self, handle=None, timeout: float = 30.0):
        """The result of `handle` (default: the latest goal sent); ExecutionRefused unless it SUCCEEDED."""
        handle = handle or self._last_goal
        future = handle.get_result_async()
        deadline = time.monotonic() + timeout
        while not future.done():
            if time.monotonic() > deadline:
                raise TimeoutError(f"no result from the controller within {timeout} s")
            time.sleep(0.005)
        answer = future.result()
        if answer.status != GoalStatus.STATUS_SUCCEEDED:
            raise ExecutionRefused(
                f"the controller ended the trajectory with status {answer.status}, error {answer.result.error_code}: "
                f"{answer.result.error_string}"
            )
        return answer.result

    def move_to(
        self, q_target, peak_speed: float, duration: float | None = None, start_in: float = 0.3, settle: float = 0.05
    ) -> int:
        """A minimum-jerk move from the arm's state to q_target (rad), waited for `settle` s past its end.

        Its duration is `duration` (s), or the time that keeps the farthest joint under
        `peak_speed` (rad/s; at least 1 s). No move when the arm is already there (1e-4 rad).
        Returns the move's end time (ns, node clock).
        """
        q_now = self.wait_for_joint_state()
        q_target = np.asarray(q_target, dtype=float)
        distance = float(np.abs(q_target - q_now).max())
        if distance < 1e-4:
            return self.node.get_clock().now().nanoseconds
        # A minimum-jerk move peaks at 1.875 times its mean speed.
        duration = duration or max(1.0, 1.875 * distance / peak_speed)
        move = minimum_jerk(self.record.joint_names, q_now, q_target, duration)
        end_ns = self.send(move.with_start_state(q_now), start_in=start_in) + int(duration * 1e9)
        wait_until(self.node, end_ns + int(settle * 1e9))
        if self._action is not None:
            self.wait_for_result()
        return end_ns

    def publish(self, msg: JointTrajectory) -> None:
        """Publish a JointTrajectory message as it is."""
        self._trajectory_pub.publish(msg)


# A service answers a client over endpoints both sides must have discovered; a server that has not yet
# matched a new client's response reader drops the answer ("failed to send response (timeout)", rmw), so a
# service that answers at once (a refusal) is lost to a client created for that call on a loaded machine.
# Clients are therefore kept per node and service, and a new one waits FIRST_CALL_SETTLE s after it
# has found the server before its first request.
FIRST_CALL_SETTLE = 0.3  # s
_clients: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # node -> {(type, resolved name): client}
_clients_lock = threading.Lock()


def call_service(node: Node, service_type, name: str, request, timeout: float = 10.0):
    """Call a service and wait for the answer (the node spins elsewhere); TimeoutError if none comes.

    The client is made on the first call of `node` to that service and kept for the next ones (see
    FIRST_CALL_SETTLE above).
    """
    name = node.resolve_service_name(name)  # as resolved in the node's namespace, also for the messages
    with _clients_lock:
        clients = _clients.setdefault(node, {})
        client = clients.get((service_type, name))
        first = client is None
        if first:
            client = clients[(service_type, name)] = node.create_client(service_type, name)
    if not client.wait_for_service(timeout_sec=timeout):
        raise TimeoutError(f"service {name} is not available: is its node running?")
    if first:
        time.sleep(FIRST_CALL_SETTLE)
    future = client.call_async(request)
    deadline = time.monotonic() + timeout
    while not future.done():
        if time.monotonic() > deadline:
            client.remove_pending_request(future)
            raise TimeoutError(f"service {name} did not answer within {timeout} s")
        time.sleep(0.005)
    return future.result()


def set_node_parameters(node: Node, target: str, values: dict, timeout: float = 10.0) -> None:
    """Set parameters of the node named `target`; RuntimeError if refused.

    target: a node name relative to `node`'s namespace ("mock_ur5e_driver") or absolute ("/cell1/mock_ur5e_driver").
    """
    request = SetParameters.Request(
        parameters=[Parameter(name, value=v).to_parameter_msg() for name, v in values.items()]
    )
    response = call_service(node, SetParameters, f"{target}/set_parameters", request, timeout)
    refused = [f"{p.name}: {r.reason}" for p, r in zip(request.parameters, response.results) if not r.successful]
    if refused:
        raise RuntimeError(f"{target} refused parameters: " + "; ".join(refused))


def get_node_parameter(node: Node, target: str, name: str, timeout: float = 10.0):
    """The value of parameter `name` of the node named `target` (as set_node_parameters); KeyError if it has none."""
    response = call_service(
        node, GetParameters, f"{target}/get_parameters", GetParameters.Request(names=[name]), timeout
    )
    if not response.values or response.values[0].type == ParameterType.PARAMETER_NOT_SET:
        raise KeyError(f"{target} has no parameter {name}")
    return parameter_value_to_python(response.values[0])


def spin_in_background(node: Node) -> tuple[SingleThreadedExecutor, threading.Thread]:
    """Spin `node` on its own executor in a daemon thread; shut the executor down to stop."""
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    return executor, thread


def wait_until(node: Node, t_ns: int) -> None:
    """Sleep until the node's clock reaches t_ns; RuntimeError if ROS shuts down first."""
    while node.get_clock().now().nanoseconds < t_ns:
        if not node.context.ok():
            raise RuntimeError("ROS was shut down while waiting")
        time.sleep(0.005)


__all__ = [
    "DriverClient",
    "ExecutionRefused",
    "JointStateRecord",
    "call_service",
    "get_node_parameter",
    "set_node_parameters",
    "spin_in_background",
    "wait_until",
]
