"""mock_ur5e_driver_node: stands in for ur_robot_driver in tests and in the simulated workcell.

Speaks the driver's topic interface: publishes sensor_msgs/JointState on /joint_states at the
controller rate (500 Hz) and executes trajectory_msgs/JointTrajectory received on
/scaled_joint_trajectory_controller/joint_trajectory with the joint trajectory controller's
checks and interpolation. A rejected trajectory is logged with its reason; the arm stays put.

Fast mode (`fast_mode: true`) runs on simulated time: every 2 ms of wall time the driver
advances the clock by `fast_mode_steps_per_tick` controller periods, as fast as the machine
allows, publishing /clock once at the tick's end time and then the tick's joint states (so
the clock never lags the data, and the other nodes, on use_sim_time, get one /clock message
per tick rather than one per state). The rate can be changed at run time: a client that
needs the CPU for a while (the demo, while it plans) sets it to 1, real time.

With `simulate_workcell` (default) it also runs the simulated tray in step with the motion:
objects set through /mock/set_objects slide under the tray physics, a synthetic contact
microphone streams AudioChunk on `audio_topic` (stamped on the /joint_states clock), and the
ground truth is published under /mock/ (object_truth, slip_onsets).

Friction check (`reject_friction_violations`, default true, settable at run time with
`ros2 param set`): a trajectory whose executed motion, sampled at 500 Hz from the state it
starts from, breaks the Coulomb cone of an object on the simulated tray (by more than
`friction_tolerance`) is rejected like one that breaks the joint limits, whoever sent it.
Data collection, which makes objects slide on purpose, switches it off.
"""

from __future__ import annotations

import array
import math

import numpy as np
from geometry_msgs.msg import Point
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory
from tray_transport_interfaces.msg import AudioChunk, ObjectTruth, SlipEvent
from tray_transport_interfaces.srv import SetObjects

from tray_transport.description import CONFIG_DIR, DEFAULT_ROBOT_CONFIG, PAPER_START_POSITIONS, RobotConfig
from tray_transport.friction import TransportedObject
from tray_transport.mock_arm import MockArm
from tray_transport.nodes.conversions import (
    nanoseconds_to_time,
    time_to_nanoseconds,
    slip_event_msg,
    trajectory_from_msg,
    transport_object_from_msg,
)
from tray_transport.nodes.runner import run_node
from tray_transport.robot import TrayRobot
from tray_transport.sim.contact_mic import ContactMicConfig
from tray_transport.sim.tray_physics import VibrationModel, robot_tray_motion
from tray_transport.sim.workcell import WorkcellSimulation
from tray_transport.trajectory import TrajectoryRejected, validate
from tray_transport.transport_request import RequestError, check_executed_friction, check_objects


class MockUR5eDriver(Node):
    def __init__(self):
        super().__init__("mock_ur5e_driver")
        param = self._parameter
        config_path = param("robot_config", "", "Robot config YAML; empty: the package's ur5e.yaml")
        initial = param("initial_positions", list(PAPER_START_POSITIONS), "Joint positions at start-up, rad")
        rate = param("publish_rate", 500.0, "/joint_states rate, Hz (UR e-Series: 500)")
        check_limits = param("check_joint_limits", True, "Reject trajectories whose interpolation leaves the limits")
        trajectory_topic = param(
            "trajectory_topic", "/scaled_joint_trajectory_controller/joint_trajectory", "Trajectories, as ur_robot_driver"
        )
        joint_states_topic = param("joint_states_topic", "/joint_states", "Joint state topic")

        config = RobotConfig.load(config_path or DEFAULT_ROBOT_CONFIG)
        limits = (config.position_lower, config.position_upper, config.velocity_limit) if check_limits else (None,) * 3
        self.arm = MockArm(config.joint_names, initial, *limits)
        self._period_ns = int(round(1e9 / rate))
        self._fast = param("fast_mode", False, "Run on simulated time, publishing /clock, faster than real time")
        self.declare_parameter(
            "fast_mode_steps_per_tick", 10,
            ParameterDescriptor(description="Fast mode: controller periods per 2 ms of wall time (settable at run time; "
                                            "1 is real time)", integer_range=[IntegerRange(from_value=1, to_value=100)]),
        )
        # Simulated time starts at 1000 s (0 reads as 'unset' to ROS time users).
        self._sim_ns = 1_000_000_000_000
        # Times handed to the arm are seconds since this epoch, so float64 keeps ns resolution.
        self._epoch_ns = self._now_ns()
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self._state_pub = self.create_publisher(JointState, joint_states_topic, reliable)
        self.create_subscription(JointTrajectory, trajectory_topic, self._on_trajectory, reliable)

        self.declare_parameter(
            "reject_friction_violations",
            True,
            ParameterDescriptor(description="Reject trajectories that break the Coulomb cone of an object on the simulated tray"),
        )
        self._friction_tolerance = param("friction_tolerance", 1e-3, "Friction check: margin allowed below 0, m/s^2")
        self.workcell = None
        if param("simulate_workcell", True, "Run the simulated tray, objects and contact microphone"):
            self._start_workcell(config, param, reliable)
        if self._fast:
            self._clock_pub = self.create_publisher(Clock, "/clock", QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE))
            self.create_timer(0.002, lambda: self._fast_tick(self.get_parameter("fast_mode_steps_per_tick").value))
        else:
            self.create_timer(1.0 / rate, self._publish_state)
        self.get_logger().info(
            f"mock {config.name} driver up: /joint_states at {rate:.0f} Hz, trajectories on {trajectory_topic}"
            + (", simulated workcell on" if self.workcell else "")
            + (", fast mode on simulated time (/clock)" if self._fast else "")
            + (", friction check on" if self.workcell and self._checks_friction() else "")
        )

    def _now_ns(self) -> int:
        """The driver's clock: wall (ROS) time, or the simulated time in fast mode."""
        return self._sim_ns if self._fast else self.get_clock().now().nanoseconds

    def _fast_tick(self, steps: int) -> None:
        self._clock_pub.publish(Clock(clock=nanoseconds_to_time(self._sim_ns + steps * self._period_ns)))
        for _ in range(steps):
            self._sim_ns += self._period_ns
            self._publish_state()

    def _parameter(self, name, default, description):
        return self.declare_parameter(name, default, ParameterDescriptor(description=description, read_only=True)).value

    def _start_workcell(self, config, param, reliable) -> None:
        vibration = VibrationModel(
            normal_gain=param("vibration_normal_gain", 0.35, "Normal vibration amplitude at 1 m/s, in g"),
            tangential_gain=param("vibration_tangential_gain", 0.0, "Tangential vibration amplitude at 1 m/s, in g"),
            exponent=param("vibration_exponent", 1.5, "Vibration amplitude ~ speed^exponent"),
        )
        self.robot = TrayRobot(config)
        self.workcell = WorkcellSimulation(
            self.robot,
            self.arm,
            start_time=0.0,
            vibration=vibration,
            kinetic_ratio=param("kinetic_ratio", 0.8, "mu_k / mu_s of every object"),
            physics_rate=param("physics_rate", 2000.0, "Tray physics rate, Hz (>= 1000)"),
            mic_config=ContactMicConfig.load(
                param("contact_mic_config", "", "Contact microphone YAML; empty: the package's contact_mic.yaml")
                or CONFIG_DIR / "contact_mic.yaml"
            ),
            seed=param("audio_seed", 0, "Seed of the synthetic microphone's noise"),
            history_rate=100.0,
        )
        self._chunk_frames = param("audio_chunk_frames", 1024, "Frames per AudioChunk (512-2048)")
        self._audio_pub = self.create_publisher(
            AudioChunk, param("audio_topic", "/mock/contact_mic", "Synthetic microphone topic"), qos_profile_sensor_data
        )
        self._truth_pub = self.create_publisher(ObjectTruth, "/mock/object_truth", reliable)
        self._onset_pub = self.create_publisher(SlipEvent, "/mock/slip_onsets", reliable)
        self._onsets_sent: list[int] = []  # slip onsets already published, per object
        self.create_service(SetObjects, "/mock/set_objects", self._on_set_objects)
        self.create_service(Trigger, "/mock/reset_objects", self._on_reset_objects)
        self.create_timer(1.0 / param("truth_rate", 50.0, "/mock/object_truth rate, Hz"), self._publish_truth)

    # Driver interface ---------------------------------------------------------------------------
    def _seconds(self, nanoseconds: int) -> float:
        return (nanoseconds - self._epoch_ns) * 1e-9

    def _stamp(self, seconds: float):
        return nanoseconds_to_time(self._epoch_ns + int(round(seconds * 1e9)))

    def _on_trajectory(self, msg: JointTrajectory) -> None:
        now_ns = self._now_ns()
        stamp_ns = time_to_nanoseconds(msg.header.stamp)
        start_ns = stamp_ns if stamp_ns > 0 else now_ns
        try:
            trajectory = trajectory_from_msg(msg)
            if self.workcell is not None and self._checks_friction():
                self._check_friction(trajectory, self._seconds(start_ns))
            self.arm.submit(trajectory, self._seconds(start_ns), self._seconds(now_ns))
        except TrajectoryRejected as rejection:
            self.get_logger().error(f"trajectory rejected: {rejection}")
            return
        self.get_logger().info(
            f"executing a trajectory of {len(msg.points)} points over {trajectory.duration:.3f} s, "
            f"starting in {(start_ns - now_ns) * 1e-9:+.3f} s"
        )

    def _checks_friction(self) -> bool:
        return bool(self.get_parameter("reject_friction_violations").value)

    def _check_friction(self, trajectory, start: float) -> None:
        """TrajectoryRejected if the motion from the arm's state at `start` (s) slides an object on the tray."""
        validate(trajectory, self.arm.joint_names)  # well-formed before it is sampled
        physics = self.workcell.physics
        on_tray = [
            TransportedObject(o.name, (*physics.position[j], physics.height[j]), o.mu_s, o.mass)
            for j, o in enumerate(self.workcell.objects)
            if not physics.fallen[j]
        ]
        executed = trajectory.reordered(self.arm.joint_names).with_start_state(*self.arm.sample_at(start))
        try:
            check_executed_friction(self.robot, executed, on_tray, tolerance=self._friction_tolerance)
        except TrajectoryRejected as rejection:
            raise TrajectoryRejected(f"{rejection} (reject_friction_violations is on)") from None

    def _publish_state(self) -> None:
        now_ns = self._now_ns()
        q, qd, _ = self.arm.report(self._seconds(now_ns))  # advances the workcell too
        msg = JointState()
        msg.header.stamp = nanoseconds_to_time(now_ns)
        msg.name = list(self.arm.joint_names)
        msg.position = q.tolist()
        msg.velocity = qd.tolist()
        self._state_pub.publish(msg)
        if self.workcell is not None:
            self._publish_audio()
            self._publish_new_onsets()

    # Simulated workcell -------------------------------------------------------------------------
    def _publish_audio(self) -> None:
        for block in self.workcell.pop_chunks(self._chunk_frames):
            chunk = AudioChunk()
            chunk.header.stamp = self._stamp(block.stamp)
            chunk.header.frame_id = "tray"
            chunk.sample_rate = self.workcell.sample_rate
            chunk.channels = 1
            chunk.first_sample_index = block.first_sample_index
            # array('f') is taken as is; a list would be range-checked element by element (6x slower).
            chunk.data = array.array("f", (block.samples.astype(np.float32) / 32768.0).tobytes())
            self._audio_pub.publish(chunk)

    def _publish_new_onsets(self) -> None:
        for j, onsets in enumerate(self.workcell.physics.slip_onsets):
            for t in onsets[self._onsets_sent[j] :]:
                self._onset_pub.publish(self._slip_event(j, t))
            self._onsets_sent[j] = len(onsets)

    def _slip_event(self, index: int, t: float) -> SlipEvent:
        """A ground-truth slip onset: the arm's state and the tray's motion at that instant."""
        q, qd, qdd = self.arm.sample_at(t)
        stamp_ns = self._epoch_ns + int(round(t * 1e9))
        state = JointState(name=list(self.arm.joint_names), position=q.tolist(), velocity=qd.tolist())
        state.header.stamp = nanoseconds_to_time(stamp_ns)
        motion = robot_tray_motion(self.robot, q, qd, qdd)
        # score inf: ground truth, not a detection
        return slip_event_msg(motion, stamp_ns, stamp_ns, state, self.workcell.objects[index], math.inf)

    def _publish_truth(self) -> None:
        physics = self.workcell.physics
        msg = ObjectTruth()
        msg.header.stamp = nanoseconds_to_time(self._now_ns())
        msg.header.frame_id = "tray"
        msg.names = [o.name for o in self.workcell.objects]
        msg.positions = [
            Point(x=float(p[0]), y=float(p[1]), z=float(h)) for p, h in zip(physics.position, physics.height)
        ]
        start = np.array([o.centroid[:2] for o in self.workcell.objects]).reshape(-1, 2)
        msg.displacement_mm = (1e3 * np.linalg.norm(physics.position - start, axis=1)).tolist()
        msg.sliding = [bool(s) for s in physics.sliding]
        msg.fell_off = [bool(f) for f in physics.fallen]
        msg.slip_count = [len(o) for o in physics.slip_onsets]
        self._truth_pub.publish(msg)

    def _on_set_objects(self, request: SetObjects.Request, response: SetObjects.Response) -> SetObjects.Response:
        objects = [transport_object_from_msg(o) for o in request.objects]
        try:
            check_objects(objects, self.robot.tray_radius)
        except RequestError as error:
            response.success, response.message = False, str(error)
            return response
        self.workcell.set_objects(objects)
        self._onsets_sent = [0] * len(objects)
        response.success, response.message = True, f"{len(objects)} objects on the tray"
        self.get_logger().info(response.message + ": " + ", ".join(o.name for o in objects))
        return response

    def _on_reset_objects(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self.workcell.set_objects(self.workcell.objects)
        self._onsets_sent = [0] * len(self.workcell.objects)
        response.success, response.message = True, "objects back at their set positions, at rest"
        return response


def main(args=None):
    run_node(MockUR5eDriver, args)


if __name__ == "__main__":
    main()
