"""planner_node: serves /plan_transport (tray_transport_interfaces/srv/PlanTransport).

Plans the fastest trajectory that keeps every object on the tray from sliding, with the
SQP of tray_transport.planner. Listens to /joint_states (for "start from the current
state") and to /friction_model (transient local) for learned friction models, which take
effect for the next request without a restart.

Callback groups: the service runs in its own mutually exclusive group (one plan at a time),
/friction_model in another, on a multi-threaded executor, so a long plan never delays a
newly trained model. /joint_states (500 Hz, 2,850 Hz from the mock in fast mode) arrive on a
listener node of this process spun by its own single-threaded executor thread: rclpy's
multi-threaded executor costs ~3x more per message, and the states never wait for a plan.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time

import numpy as np
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from tray_transport_interfaces.msg import FrictionModel as FrictionModelMsg
from tray_transport_interfaces.srv import PlanTransport

from tray_transport.description import DEFAULT_ROBOT_CONFIG, PAPER_START_POSITIONS, RobotConfig
from tray_transport.friction import FrictionModel, SampledFrictionScale
from tray_transport.learning import load_alpha
from tray_transport.nodes.conversions import time_to_nanoseconds, trajectory_to_msg, transport_object_from_msg
from tray_transport.nodes.draining import create_draining_subscription
from tray_transport.nodes.runner import run_node
from tray_transport.planner import PlannerSettings, TransportPlanner
from tray_transport.robot import TrayRobot
from tray_transport.trajectory import BadJointState, JointStateCheck
from tray_transport.transport_request import (
    RequestError,
    TransportRequest,
    build_problem,
    pose_from_position_quaternion,
)

SETTING_DESCRIPTIONS = {
    "horizon": "H, steps of the trajectory",
    "initial_t_step": "Upper end of the t_step search, s (the paper: 0.25)",
    "t_step_tolerance": "The search stops when t_step changes by less than this, s",
    "acceleration_limit": "Joint acceleration limit, rad/s^2 (every joint)",
    "jerk_limit": "Joint jerk limit, rad/s^3 (every joint)",
    "velocity_scale": "Fraction of the URDF joint velocity limits used",
    "interior_points": "Friction constraint points inside every step",
    "friction_buffer": "The linearised cone asks for at least this margin, m/s^2",
    "lift_off_epsilon": "Lower bound on the normal acceleration a.n, m/s^2",
    "penalty": "Exact-penalty weight on the friction slack, per m/s^2",
    "proximal_weight": "Weight of the proximal step term (accelerations scaled by their limit)",
    "max_sqp_iterations": "SQP iterations allowed at one t_step",
    "search_jerk_weight": "Jerk cost weight during the t_step search",
    "polish_iterations": "Jerk-minimising SQP iterations at the final t_step",
    "max_verification_rounds": "500 Hz checks that may add constraint points, per t_step",
    "check_rate": "Rate of the final check of the executed motion, Hz (the controller's)",
    "max_planning_time": "A plan gives up after this long, s",
    "working_band": "QP rows this close to their bound (in their unit) enter the working set",
    "friction_band_unit": "Unit of the friction rows' slack for the working band, m/s^2",
}


class PlannerNode(Node):
    def __init__(self):
        super().__init__("planner")
        defaults = PlannerSettings()
        for field in dataclasses.fields(PlannerSettings):
            if field.name in SETTING_DESCRIPTIONS:
                self.declare_parameter(
                    field.name,
                    getattr(defaults, field.name),
                    ParameterDescriptor(description=SETTING_DESCRIPTIONS[field.name], read_only=True),
                )
        self.declare_parameter(
            "robot_config", "", ParameterDescriptor(description="Robot config YAML; empty: the package's ur5e.yaml", read_only=True)
        )
        self.declare_parameter(
            "ik_seed",
            list(PAPER_START_POSITIONS),
            ParameterDescriptor(description="Joint angles (rad) the start IK prefers before any /joint_states", read_only=True),
        )
        self.declare_parameter(
            "joint_states_topic", "/joint_states", ParameterDescriptor(description="Joint state topic", read_only=True)
        )
        self.declare_parameter(
            "joint_state_timeout",
            0.5,
            ParameterDescriptor(
                description="Start from the current state only if /joint_states arrived this recently, s (wall time)",
                read_only=True,
            ),
        )
        self.joint_state_timeout = self.get_parameter("joint_state_timeout").value
        settings = PlannerSettings(
            **{name: self.get_parameter(name).value for name in SETTING_DESCRIPTIONS}
        )
        config = RobotConfig.load(self.get_parameter("robot_config").value or DEFAULT_ROBOT_CONFIG)
        self.robot = TrayRobot(config)
        self.planner = TransportPlanner(self.robot, settings)
        self.seed = np.array(self.get_parameter("ik_seed").value, dtype=float)

        self._lock = threading.Lock()  # guards the joint state and the model table
        self._joint_state: np.ndarray | None = None
        self._joint_state_received = 0.0  # time.monotonic() of its arrival
        self._joint_state_check = JointStateCheck(self.robot.joint_names, self.joint_state_timeout)
        self._models: dict[str, FrictionModel] = {}
        self._current_model: str | None = None

        topics = MutuallyExclusiveCallbackGroup()
        # Named after this node and deaf to the command line's remaps (a `__node:=` remap would
        # give it this node's name); its topic is this node's, remaps applied.
        self._state_listener = Node(f"{self.get_name()}_joint_states", namespace=self.get_namespace(),
                                    context=self.context, use_global_arguments=False, start_parameter_services=False)
        create_draining_subscription(
            self._state_listener,
            JointState,
            self.resolve_topic_name(self.get_parameter("joint_states_topic").value),
            self._on_joint_state,
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE),
        )
        self._state_executor = SingleThreadedExecutor(context=self.context)
        self._state_executor.add_node(self._state_listener)
        self._state_thread = threading.Thread(target=self._spin_state_listener, daemon=True)
        self._state_thread.start()
        latched = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.create_subscription(FrictionModelMsg, "/friction_model", self._on_friction_model, latched, callback_group=topics)
        self.create_service(
            PlanTransport, "/plan_transport", self._on_plan, callback_group=MutuallyExclusiveCallbackGroup()
        )
        self.get_logger().info(
            f"serving /plan_transport (H = {settings.horizon}, a_max = {settings.acceleration_limit} rad/s^2, "
            f"j_max = {settings.jerk_limit} rad/s^3)"
        )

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
        if not msg.name or msg.name in ("none", "coulomb", "learned"):
            self.get_logger().error(f"ignoring a friction model named '{msg.name}': the name is reserved")
            return
        # The trained network itself when its weights are named, else the sampled curve.
        try:
            alpha = load_alpha(msg.weights_path).exported() if msg.weights_path else SampledFrictionScale(msg.speeds, msg.alphas)
        except ValueError as error:
            self.get_logger().error(f"ignoring friction model '{msg.name}' (the previous one stays): {error}")
            return
        with self._lock:
            self._models[msg.name] = FrictionModel.learned(msg.name, alpha)
            self._current_model = msg.name
        speeds, alphas = alpha.curve() if msg.weights_path else (alpha.speeds, alpha.alphas)
        self.get_logger().info(
            f"friction model '{msg.name}' v{msg.version} ({msg.material}, mu_s {msg.mu_s}) in force: "
            f"alpha from {alphas.min():.3f} to {alphas.max():.3f} over {speeds[0]:.2f}-{speeds[-1]:.2f} m/s"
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
            friction_model=request.friction_model,
            duration=request.duration,
            start_pose=None if request.start_from_current_state else pose(request.start, "start"),
            start_frame=request.start.header.frame_id,
        )

    def _on_plan(self, request: PlanTransport.Request, response: PlanTransport.Response) -> PlanTransport.Response:
        with self._lock:
            current_q = None if self._joint_state is None else self._joint_state.copy()
            current_age = time.monotonic() - self._joint_state_received
            models, current_model = dict(self._models), self._current_model
        try:
            problem = build_problem(
                self._request_from_msg(request), self.robot, current_q, self.seed, models, current_model,
                current_age, self.joint_state_timeout,
            )
        except RequestError as error:
            response.success, response.message = False, str(error)
            self.get_logger().warn(f"plan request refused: {error}")
            return response
        result = self.planner.plan(problem)
        response.success = result.success
        response.planning_time = result.planning_time
        response.sqp_iterations = result.sqp_iterations
        response.qp_solves = result.qp_solves
        response.search_steps = result.search_steps
        if result.success:
            response.trajectory = trajectory_to_msg(result.trajectory(self.robot.joint_names))
            response.duration = result.duration
            response.t_step = result.t_step
            response.min_friction_margin = result.min_friction_margin if math.isfinite(result.min_friction_margin) else 0.0
            response.message = (
                f"{result.message}: {result.duration:.4f} s in {result.planning_time:.3f} s planning, "
                f"{result.sqp_iterations} SQP iterations, {result.search_steps} search steps, "
                f"min friction margin at {self.planner.settings.check_rate:.0f} Hz "
                f"{result.min_friction_margin:.4f} m/s^2"
            )
            self.get_logger().info(f"planned '{request.friction_model}' with {len(problem.objects)} objects: {response.message}")
        else:
            response.message = result.message
            self.get_logger().warn(f"planning failed: {result.message}")
        return response


    def _spin_state_listener(self) -> None:
        try:
            self._state_executor.spin()
        except ExternalShutdownException:  # Ctrl-C shut the context down: destroy_node follows
            pass

    def destroy_node(self):
        # The listener's thread must be out of its wait before its subscription is freed.
        self._state_executor.shutdown()
        self._state_thread.join(timeout=5.0)
        self._state_listener.destroy_node()
        return super().destroy_node()


def main(args=None):
    run_node(PlannerNode, args, make_executor=lambda: MultiThreadedExecutor(num_threads=3))


if __name__ == "__main__":
    main()
