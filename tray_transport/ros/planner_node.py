"""planner_node: serves plan_transport (tray_transport_interfaces/srv/PlanTransport).

Plans the fastest trajectory that keeps every object on the tray from sliding, with the
SQP of tray_transport.planning. Listens to joint_states (for "start from the current
state") and to friction_model (transient local) for learned friction models, which take
effect for the next request without a restart. A request whose friction_model is empty is
planned with `default_friction_model`. The last plan's tray path is drawn on `markers` (latched).

Names are relative, resolved in the node's namespace: under `-r __ns:=/cell1` it serves
/cell1/plan_transport and listens to /cell1/joint_states and /cell1/friction_model.

Parameters (tray_transport.ros.parameters): every field of
tray_transport.planning.settings.PlannerSettings, declared from its metadata (description,
range), and the node's own PlannerNodeSettings; config/planner.yaml overrides the defaults.
All are settable at run time, checked against their ranges and by building the settings, and
taken from the next request on, except those whose descriptor says why they are read-only
(check_rate, robot_config, joint_states_topic, models_dir).

Friction models are checked by tray_transport.learning.friction_intake before they are taken (alpha
in (0, 1], bounded curves, weights only from regular files under `models_dir`); a refused
one is logged with the reason and the previous model stays. They are checked and taken on a
worker thread in arrival order, so a slow or hostile file never holds up the callback.

Callback groups: the service runs in its own mutually exclusive group (one plan at a time),
friction_model in another, on a multi-threaded executor, so a long plan never delays a
newly trained model. joint_states (500 Hz, 2,850 Hz from the mock in fast mode) arrive on a
listener node of this process spun by its own single-threaded executor thread: rclpy's
multi-threaded executor costs ~3x more per message, and the states never wait for a plan.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import itertools
import math
import threading
import time
from pathlib import Path

import numpy as np
import threadpoolctl
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from tray_transport_interfaces.msg import FrictionModel as FrictionModelMsg
from tray_transport_interfaces.srv import PlanTransport
from visualization_msgs.msg import MarkerArray

from tray_transport.learning.friction_intake import FrictionModelTable, ModelRefused, load_weights
from tray_transport.model.description import PAPER_START_POSITIONS, RobotConfig
from tray_transport.model.joint_state import BadJointState, JointStateCheck
from tray_transport.model.robot import TrayRobot
from tray_transport.physics.friction import MAX_CURVE_POINTS, FrictionModel, SampledFrictionScale
from tray_transport.planning import PlannerSettings, TransportPlanner
from tray_transport.planning.request import RequestError, TransportRequest, build_problem, pose_from_position_quaternion
from tray_transport.resources import DEFAULT_ROBOT_CONFIG
from tray_transport.ros.conversions import time_to_nanoseconds, trajectory_to_msg, transport_object_from_msg
from tray_transport.ros.draining import create_draining_subscription
from tray_transport.ros.markers import MARKERS_TOPIC, tray_path_marker
from tray_transport.ros.parameters import FIXED_AT_START, SettingsParameters, setting
from tray_transport.ros.qos import LATCHED
from tray_transport.ros.runner import run_node
from tray_transport.ros.spin_thread import SpinThread

RESERVED_MODEL_NAMES = ("none", "coulomb", "learned")
# The PlannerSettings that cannot change at run time, and why (every other one is read per plan).
PLANNER_READ_ONLY = {
    "check_rate": "unsafe: a plan is verified at this rate as the controller executes it (500 Hz); at a lower "
    "rate a motion whose executed samples leave the friction cone would pass",
}


@dataclasses.dataclass
class PlannerNodeSettings:
    """planner_node's own parameters (the planner's are PlannerSettings); config/planner.yaml overrides them."""

    robot_config: str = setting(
        "",
        "Robot config YAML; empty: the package's ur5e.yaml",
        read_only=f"{FIXED_AT_START} (the robot model is built)",
    )
    ik_seed: tuple[float, ...] = setting(
        tuple(PAPER_START_POSITIONS),
        "Joint angles the start IK prefers before any joint_states",
        unit="rad",
        low=-2 * math.pi,
        high=2 * math.pi,
    )
    joint_states_topic: str = setting(
        "joint_states",
        "Joint state topic (relative: in the node's namespace)",
        read_only=f"{FIXED_AT_START} (the subscription is made)",
    )
    joint_state_timeout: float = setting(
        0.5,
        "Start from the current state only if joint_states arrived this recently (wall time)",
        unit="s",
        low=0.01,
        high=60.0,
    )
    models_dir: str = setting(
        "~/.ros/tray_transport/models",
        "Friction model weights are read only from regular files under this directory (the trainer's "
        "<data_dir>/models; '~' is expanded)",
        read_only="unsafe: a run-time change would widen what any friction_model publisher can make the planner load",
    )
    default_friction_model: str = setting(
        "coulomb",
        "Friction model of a request that leaves friction_model empty: 'coulomb', 'learned' (the latest learned "
        "model) or a learned model's name; never 'none'",
    )

    def __post_init__(self):
        if len(self.ik_seed) != 6:
            raise ValueError(f"ik_seed must hold 6 joint angles, got {len(self.ik_seed)}")
        name = self.default_friction_model
        if name in ("", "none") or len(name) > 64 or name != name.strip():
            raise ValueError(
                "default_friction_model must be 'coulomb', 'learned' or a model's name (at most 64 characters), "
                f"not 'none': a request that names no model is planned with friction; got {name[:80]!r}"
            )


class PlannerNode(Node):
    def __init__(self, **node_options):
        """node_options: passed to rclpy's Node (context, parameter_overrides, ...)."""
        super().__init__("planner", **node_options)
        self.core_parameters = SettingsParameters(self, PlannerSettings, read_only=PLANNER_READ_ONLY)
        self.node_parameters = SettingsParameters(self, PlannerNodeSettings)
        own = self.node_parameters.settings
        self.joint_state_timeout = own.joint_state_timeout
        self.models_dir = Path(own.models_dir).expanduser()
        settings = self.core_parameters.settings
        config = RobotConfig.load(own.robot_config or DEFAULT_ROBOT_CONFIG)
        self.robot = TrayRobot(config)
        self.planner = TransportPlanner(self.robot, settings)
        self.node_parameters.on_change(self._on_node_settings)

        self._lock = threading.Lock()  # guards the joint state
        self._joint_state: np.ndarray | None = None
        self._joint_state_received = 0.0  # time.monotonic() of its arrival
        self._joint_state_check = JointStateCheck(self.robot.joint_names, self.joint_state_timeout)
        self.models = FrictionModelTable()
        self._model_messages = itertools.count(1)  # arrival order of /friction_model messages
        # One worker checks and takes every model in arrival order, off the model callback: a
        # weights file never holds up the callback, and a model's memory is made and freed on
        # one thread (made on the executor's threads, 100 models after 10 grew the RSS by 1.7-6.4
        # MiB; on one thread by 0.4-2.6 MiB).
        self._model_worker = concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="models")

        topics = MutuallyExclusiveCallbackGroup()
        # Named after this node and deaf to the command line's remaps (a `__node:=` remap would
        # give it this node's name); its topic is this node's, remaps applied.
        self._state_listener = Node(
            f"{self.get_name()}_joint_states",
            namespace=self.get_namespace(),
            context=self.context,
            use_global_arguments=False,
            start_parameter_services=False,
        )
        create_draining_subscription(
            self._state_listener,
            JointState,
            self.resolve_topic_name(own.joint_states_topic),
            self._on_joint_state,
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE),
        )
        state_executor = SingleThreadedExecutor(context=self.context)
        state_executor.add_node(self._state_listener)
        self._state_spin = SpinThread(state_executor, "joint states")
        latched = QoSProfile(
            depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
        )
        self.create_subscription(
            FrictionModelMsg, "friction_model", self._on_friction_model, latched, callback_group=topics
        )
        self._markers_pub = self.create_publisher(MarkerArray, MARKERS_TOPIC, LATCHED)  # the last plan's tray path
        self.create_service(
            PlanTransport, "plan_transport", self._on_plan, callback_group=MutuallyExclusiveCallbackGroup()
        )
        served = self.resolve_service_name("plan_transport")
        self.get_logger().info(
            f"serving {served} (H = {settings.horizon}, a_max = {settings.acceleration_limit} rad/s^2, "
            f"j_max = {settings.jerk_limit} rad/s^3, max_planning_time {settings.max_planning_time} s, "
            f"models from {self.models_dir})"
        )

    def _on_node_settings(self, settings: PlannerNodeSettings, changed: set[str]) -> None:
        """A run-time change of joint_state_timeout: the freshness asked of the state and of its stamps."""
        self.joint_state_timeout = settings.joint_state_timeout
        self._joint_state_check.restart_after = settings.joint_state_timeout

    def _on_joint_state(self, msg: JointState) -> None:
        arrival = time.monotonic()
        try:
            q, _ = self._joint_state_check.check(
                time_to_nanoseconds(msg.header.stamp), msg.name, msg.position, msg.velocity, arrival
            )
        except BadJointState as error:
            self.get_logger().warning(f"ignoring a joint state: {error}", throttle_duration_sec=5.0)
            return
        with self._lock:
            self._joint_state, self._joint_state_received = q, arrival

    def _on_friction_model(self, msg: FrictionModelMsg) -> None:
        sequence = next(self._model_messages)
        if not msg.name or msg.name in RESERVED_MODEL_NAMES:
            self.get_logger().error(f"ignoring a friction model named '{msg.name[:80]}': the name is reserved")
            return
        label = f"friction model '{msg.name[:80]}' v{msg.version} ({msg.material[:80]}, mu_s {msg.mu_s})"
        if msg.weights_path:  # the trained network itself
            self._model_worker.submit(self._load_weights, sequence, msg.name, msg.version, label, msg.weights_path)
        elif len(msg.speeds) > MAX_CURVE_POINTS or len(msg.alphas) > MAX_CURVE_POINTS:  # not even queued
            self._refused(
                label,
                f"a sampled friction curve has {max(len(msg.speeds), len(msg.alphas))} points; "
                f"at most {MAX_CURVE_POINTS} are taken",
            )
        else:
            self._model_worker.submit(self._load_curve, sequence, msg.name, msg.version, label, msg.speeds, msg.alphas)

    def _load_curve(self, sequence: int, name: str, version: int, label: str, speeds, alphas) -> None:
        try:
            alpha = SampledFrictionScale(speeds, alphas)
        except ValueError as error:
            self._refused(label, error)
            return
        self._take(sequence, name, version, label, alpha, alpha.speeds, alpha.alphas)

    def _load_weights(self, sequence: int, name: str, version: int, label: str, path: str) -> None:
        try:
            alpha = load_weights(path, self.models_dir)
        except ModelRefused as error:
            self._refused(label, error)
            return
        except Exception as error:  # nothing a file holds may end the loader
            self._refused(label, f"loading {path} failed: {type(error).__name__}: {error}")
            return
        self._take(sequence, name, version, label, alpha, *alpha.curve())

    def _refused(self, label: str, reason) -> None:
        self.get_logger().error(f"ignoring {label} (the previous one stays): {reason}")

    def _take(self, sequence: int, name: str, version: int, label: str, alpha, speeds, alphas) -> None:
        if not self.models.offer(sequence, FrictionModel.learned(name, alpha, version)):
            self.get_logger().info(f"{label} not taken: a later model of that name arrived while it loaded")
            return
        self.get_logger().info(
            f"{label} in force: alpha from {alphas.min():.3f} to {alphas.max():.3f} over "
            f"{speeds[0]:.2f}-{speeds[-1]:.2f} m/s"
        )

    def _request_from_msg(self, request: PlanTransport.Request) -> TransportRequest:
        def pose(stamped, what):
            p, o = stamped.pose.position, stamped.pose.orientation
            return pose_from_position_quaternion((p.x, p.y, p.z), (o.x, o.y, o.z, o.w), what)

        objects = [transport_object_from_msg(o) for o in request.objects]
        return TransportRequest(
            goal_pose=pose(request.goal, "goal"),
            goal_frame=request.goal.header.frame_id,
            objects=objects,
            friction_model=request.friction_model or self.node_parameters.settings.default_friction_model,
            duration=request.duration,
            max_planning_time=request.max_planning_time,
            start_pose=None if request.start_from_current_state else pose(request.start, "start"),
            start_frame=request.start.header.frame_id,
        )

    def _on_plan(self, request: PlanTransport.Request, response: PlanTransport.Response) -> PlanTransport.Response:
        with self._lock:
            current_q = None if self._joint_state is None else self._joint_state.copy()
            current_age = time.monotonic() - self._joint_state_received
        models, current_model = self.models.snapshot()
        # The settings as of this request: a run-time change takes effect from the next one.
        self.planner.settings = self.core_parameters.settings
        seed = np.array(self.node_parameters.settings.ik_seed, dtype=float)
        try:
            problem = build_problem(
                self._request_from_msg(request),
                self.robot,
                current_q,
                seed,
                models,
                current_model,
                current_age,
                self.joint_state_timeout,
            )
        except RequestError as error:
            response.success, response.message = False, str(error)
            self.get_logger().warn(f"plan request refused: {error}")
            return response
        result = self.planner.plan(problem)
        limit = self.planner.settings.max_planning_time
        clamped = ""
        if problem.max_planning_time > limit:
            clamped = f" (max_planning_time clamped to this node's {limit:g} s)"
        response.success = result.success
        response.planning_time = result.planning_time
        response.sqp_iterations = result.sqp_iterations
        response.qp_solves = result.qp_solves
        response.search_steps = result.search_steps
        response.time_optimal = result.time_optimal
        response.duration_infeasible_below = result.duration_infeasible_below
        friction = problem.friction
        response.friction_model_name = "none" if friction is None else friction.name
        response.friction_model_version = 0 if friction is None else friction.version
        if result.success:
            response.trajectory = trajectory_to_msg(result.trajectory(self.robot.joint_names))
            tray_path = np.array([self.robot.tray_pose(q)[:3, 3] for q in result.positions])  # knots 0..H
            self._markers_pub.publish(tray_path_marker(self.get_clock().now().to_msg(), tray_path))
            response.duration = result.duration
            response.t_step = result.t_step
            response.min_friction_margin = (
                result.min_friction_margin if math.isfinite(result.min_friction_margin) else 0.0
            )
            response.message = (
                f"{result.message}: {result.duration:.4f} s in {result.planning_time:.3f} s planning, "
                f"{result.sqp_iterations} SQP iterations, {result.search_steps} search steps, "
                f"min friction margin at {self.planner.settings.check_rate:.0f} Hz "
                f"{result.min_friction_margin:.4f} m/s^2{clamped}"
            )
            self.get_logger().info(
                f"planned '{request.friction_model}' with {len(problem.objects)} objects: {response.message}"
            )
        else:
            response.message = result.message + clamped
            self.get_logger().warn(f"planning failed: {response.message}")
        return response

    def destroy_node(self):
        self._model_worker.shutdown(wait=False, cancel_futures=True)
        if self._state_spin.stop():  # out of its wait before its subscription is freed
            self._state_listener.destroy_node()
        return super().destroy_node()


def main(args=None):
    # The planner's matrices are small (at most a few hundred rows): BLAS threads cost more than
    # they gain, and on a shared machine they multiply the planning time (the SQP's set-up took
    # 95-160 ms with OpenBLAS's threads and 4-16 ms without, at load 16 on 2 cores).
    threadpoolctl.threadpool_limits(1, user_api="blas")
    run_node(PlannerNode, args, make_executor=lambda: MultiThreadedExecutor(num_threads=3))


if __name__ == "__main__":
    main()
