"""mock_ur5e_driver_node: stands in for ur_robot_driver in tests and in the simulated workcell.

Speaks the driver's topic interface: publishes sensor_msgs/JointState on joint_states at the
controller rate (500 Hz, stamped on the 2 ms controller grid; a cycle the machine was too busy
for is skipped, not caught up) and executes trajectory_msgs/JointTrajectory received on
scaled_joint_trajectory_controller/joint_trajectory with the joint trajectory controller's
checks and interpolation. A rejected trajectory is logged with its reason; the arm stays put.
It also serves control_msgs/action/FollowJointTrajectory on
scaled_joint_trajectory_controller/follow_joint_trajectory, as ur_robot_driver does, with the
JTC's semantics (tray_transport.ros.follow_joint_trajectory_server): a goal gets the topic's
checks and the action's own and is rejected when it fails them (the code and reason logged),
feedback while it runs, tolerances checked every cycle, preemption, a smooth stop on cancel.
As robot_state_publisher beside ur_robot_driver, it publishes robot_description (the URDF) and
tf_static once (latched) and the arm's links on tf at `tf_publish_rate` from the last joint state
(tray_transport.ros.robot_state_broadcast).
Names are relative, resolved in the node's namespace (`-r __ns:=/cell1`: /cell1/joint_states,
/cell1/mock/set_objects, ...); only /clock is global, by ROS convention.

What is checked is the motion as executed, whoever sends it: from the arm's state (q, qd,
qdd) at the instant the trajectory takes over, to its first point and along it, sampled at
500 Hz against the position, velocity and acceleration limits (and the friction cone, below).
The takeover follows the JTC (Jazzy): a new trajectory replaces the running one; one stamped
in the future takes over at its stamp (the JTC would start moving towards the first point on
arrival); an unstamped or late one takes over `VALIDATION_LEAD` s after it arrives (the time
its checks may take), on its own clock: points already behind it are skipped, and a first
point at or behind the takeover that is not where the arm is (a first point at
time_from_start 0, a stamp in the past, a replacement stamped at the running motion's start)
would be a jump and is refused. Messages over MAX_TRAJECTORY_BYTES are refused unread; the
others are parsed (big ones in a child process: rclpy's deserialization holds the GIL, about
20 us a point) and checked in a worker thread, so that joint_states keeps its 500 Hz.

Fast mode (`fast_mode: true`) runs on simulated time: every 2 ms of wall time the driver
advances the clock by `fast_mode_steps_per_tick` controller periods, as fast as the machine
allows, publishing /clock once at the tick's end time and then the tick's joint states (so
the clock never lags the data, and the other nodes, on use_sim_time, get one /clock message
per tick rather than one per state). The rate can be changed at run time: a client that
needs the CPU for a while (the demo, while it plans) sets it to 1, real time.

With `simulate_workcell` (default) it also runs the simulated tray in step with the motion:
objects set through mock/set_objects slide under the tray physics, a synthetic contact
microphone streams AudioChunk on `audio_topic` (stamped on the joint_states clock), and the
ground truth is published under mock/ (object_truth, slip_onsets), and the simulator's own friction law
on friction_model as the model 'sim_truth' (tray_transport.sim.truth_model; latched): the oracle.
The objects are drawn for RViz on `markers` with the truth (tray_transport.ros.markers).

Friction check (`reject_friction_violations`, default true, read-only: set at start-up): a
trajectory whose executed motion, sampled at 500 Hz from the state it starts from, breaks the
Coulomb cone of an object on the simulated tray (by more than `friction_tolerance`) is
rejected like one that breaks the joint limits, whoever sent it. Data collection, which makes
objects slide on purpose, starts the driver with it false (logged as a warning). Every
safety parameter is read-only; an attempt to change one at run time is refused and logged
as a warning (rclpy does not tell who asked). The parameters are DriverSettings
(tray_transport.ros.parameters): each descriptor carries its range and, for a read-only one,
why; only fast_mode_steps_per_tick and position_disturbance (a simulated push: an offset of the
measured joint positions from the commanded ones, which the tolerances of a goal see) are
settable at run time.
"""

from __future__ import annotations

import array
import dataclasses
import math
import os
import pickle
import queue
import select
import signal
import subprocess
import sys
import threading
import time

import numpy as np
from control_msgs.action import FollowJointTrajectory
from geometry_msgs.msg import Point
from rclpy.action import ActionServer
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory
from tray_transport_interfaces.msg import AudioChunk, FrictionModel, ObjectTruth, SlipEvent
from tray_transport_interfaces.srv import SetObjects
from visualization_msgs.msg import MarkerArray

from tray_transport.hearing.motion_state import object_demand_at
from tray_transport.model.description import PAPER_START_POSITIONS, RobotConfig, urdf_xml
from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import TrayRobot
from tray_transport.model.trajectory import MAX_TRAJECTORY_POINTS, JointTrajectoryData, TrajectoryRejected, validate
from tray_transport.physics.tray_motion import robot_tray_motion
from tray_transport.planning.request import RequestError, check_executed_friction, check_objects
from tray_transport.resources import CONFIG_DIR, DEFAULT_ROBOT_CONFIG
from tray_transport.ros.conversions import (
    nanoseconds_to_time,
    slip_event_msg,
    time_to_nanoseconds,
    trajectory_from_msg,
    transport_object_from_msg,
)
from tray_transport.ros.follow_joint_trajectory_server import FollowJointTrajectoryServer
from tray_transport.ros.markers import MARKERS_TOPIC, object_markers
from tray_transport.ros.parameters import FIXED_AT_START, BadParameters, SettingsParameters, setting
from tray_transport.ros.qos import LATCHED
from tray_transport.ros.robot_state_broadcast import RobotStateBroadcaster
from tray_transport.ros.runner import run_node
from tray_transport.ros.spin_thread import SpinThread
from tray_transport.sim.contact_mic import ContactMicConfig
from tray_transport.sim.mock_arm import MockArm
from tray_transport.sim.tray_physics import VibrationModel
from tray_transport.sim.truth_model import SIM_TRUTH_MU_S, SIM_TRUTH_NAME, sim_truth_curve
from tray_transport.sim.workcell import WorkcellSimulation

MAX_TRAJECTORY_BYTES = 8 * 1024 * 1024  # a message of MAX_TRAJECTORY_POINTS 6-joint points (positions,
# velocities, accelerations) is ~5.5 MB: bigger ones are refused before they are read
IN_PROCESS_PARSE_BYTES = 64 * 1024  # ~350 points, ~8 ms of deserialization on a loaded machine; bigger: child
VALIDATION_LEAD = 0.05  # s: an unstamped or late trajectory takes over this long after it arrives
MAX_WAITING_TRAJECTORIES = 8  # received, not yet checked; more are refused
PARSER_FLAG = "--trajectory-parser"
PARSER_TIMEOUT = 120.0  # s: a child that takes longer to start or to parse one message is restarted


def parse_trajectory(raw: bytes) -> tuple[int, JointTrajectoryData]:
    """(header.stamp in ns, the trajectory) of a JointTrajectory's CDR bytes; TrajectoryRejected if unusable."""
    try:
        msg = deserialize_message(raw, JointTrajectory)
    except Exception as error:  # noqa: BLE001 - whatever rclpy raises for bytes it cannot read
        raise TrajectoryRejected(f"unreadable JointTrajectory message: {error}") from None
    if len(msg.points) > MAX_TRAJECTORY_POINTS:
        raise TrajectoryRejected(
            f"trajectory of {len(msg.points)} points; at most {MAX_TRAJECTORY_POINTS} are accepted"
        )
    return time_to_nanoseconds(msg.header.stamp), trajectory_from_msg(msg)


def serve_trajectory_parsing() -> None:
    """The child process's loop: length-prefixed CDR bytes on stdin, length-prefixed pickled
    ("ok", stamp_ns, trajectory) or ("rejected", reason) on stdout, until stdin closes."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent stops it by closing stdin
    replies = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # anything else printed goes to stderr, not into the replies
    requests = sys.stdin.buffer
    deserialize_message(serialize_message(JointTrajectory()), JointTrajectory)  # loads the type support now
    replies.write(b"R")  # ready: imports done
    replies.flush()
    while True:
        header = requests.read(8)
        if len(header) < 8:
            return
        raw = requests.read(int.from_bytes(header, "big"))
        try:
            reply = ("ok", *parse_trajectory(raw))
        except TrajectoryRejected as rejection:
            reply = ("rejected", str(rejection))
        except Exception as error:  # noqa: BLE001 - a bad message must not end the parser
            reply = ("rejected", f"unreadable JointTrajectory message: {error!r}")
        payload = pickle.dumps(reply, protocol=pickle.HIGHEST_PROTOCOL)
        replies.write(len(payload).to_bytes(8, "big") + payload)
        replies.flush()


class TrajectoryParser:
    """parse_trajectory in a child process (this module with PARSER_FLAG), so that deserializing
    a big message does not hold this process's GIL away from the 500 Hz publishing."""

    def __init__(self):
        self._process: subprocess.Popen | None = None
        self._start()

    def _start(self) -> None:
        self._process = subprocess.Popen(
            [sys.executable, "-m", "tray_transport.ros.mock_ur5e_driver_node", PARSER_FLAG],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            bufsize=0,
        )
        self._ready = False

    def wait_ready(self, timeout: float = PARSER_TIMEOUT) -> None:
        if not self._ready:
            if self._read(1, time.monotonic() + timeout) != b"R":
                raise RuntimeError("the trajectory parser process did not start")
            self._ready = True

    def _read(self, size: int, deadline: float) -> bytes:
        chunks, fd = [], self._process.stdout.fileno()
        while size > 0:
            remaining = deadline - time.monotonic()
            if remaining <= 0 or not select.select([fd], [], [], remaining)[0]:
                raise TimeoutError("the trajectory parser did not answer in time")
            chunk = os.read(fd, min(size, 1 << 20))
            if not chunk:
                raise EOFError("the trajectory parser process ended")
            chunks.append(chunk)
            size -= len(chunk)
        return b"".join(chunks)

    def parse(self, raw: bytes) -> tuple[int, JointTrajectoryData]:
        try:
            deadline = time.monotonic() + PARSER_TIMEOUT
            self.wait_ready(PARSER_TIMEOUT)
            self._process.stdin.write(len(raw).to_bytes(8, "big") + raw)
            reply = pickle.loads(self._read(int.from_bytes(self._read(8, deadline), "big"), deadline))
        except (OSError, EOFError, TimeoutError, RuntimeError) as error:
            self.close()
            self._start()
            raise TrajectoryRejected(f"the trajectory parser failed ({error}); it was restarted") from None
        if reply[0] != "ok":
            raise TrajectoryRejected(reply[1])
        return reply[1], reply[2]

    def close(self) -> None:
        if self._process is None:
            return
        try:
            self._process.stdin.close()
            self._process.wait(timeout=5)
        except (OSError, subprocess.TimeoutExpired):
            self._process.kill()
            self._process.wait()
        self._process.stdout.close()


SAFETY = "a safety limit or switch: a run-time change would let any node on the domain loosen the driver's checks"
AT_START = FIXED_AT_START


@dataclasses.dataclass
class DriverSettings:
    """mock_ur5e_driver's parameters (config/mock_ur5e_driver.yaml overrides the defaults)."""

    robot_config: str = setting(
        "", "Robot config YAML; empty: the package's ur5e.yaml", read_only=f"{AT_START} (the arm model is built)"
    )
    initial_positions: tuple[float, ...] = setting(
        tuple(PAPER_START_POSITIONS),
        "Joint positions at start-up",
        unit="rad",
        low=-2 * math.pi,
        high=2 * math.pi,
        read_only=f"{AT_START} (the arm's state at start-up)",
    )
    publish_rate: float = setting(
        500.0,
        "joint_states rate (UR e-Series: 500)",
        unit="Hz",
        low=1.0,
        high=2000.0,
        read_only=f"{AT_START} (the controller's timer and stamp grid)",
    )
    check_joint_limits: bool = setting(
        True, "Reject trajectories whose executed motion leaves the limits", read_only=SAFETY
    )
    acceleration_limit: float = setting(
        40.0,
        "Joint acceleration limit, every joint (UR publishes none; about what the shoulder's 150 N m gives the arm "
        "with the tray, 3.8 kg m^2 about the base axis); a velocity step counts as step / 2 ms",
        unit="rad/s^2",
        low=0.1,
        high=1000.0,
        read_only=SAFETY,
    )
    trajectory_topic: str = setting(
        "scaled_joint_trajectory_controller/joint_trajectory",
        "Trajectories, as ur_robot_driver (relative: in the node's namespace)",
        read_only=f"{AT_START} (the subscription is made)",
    )
    joint_states_topic: str = setting(
        "joint_states",
        "Joint state topic (relative: in the node's namespace)",
        read_only=f"{AT_START} (the publisher is made)",
    )
    follow_joint_trajectory_action: str = setting(
        "scaled_joint_trajectory_controller/follow_joint_trajectory",
        "FollowJointTrajectory action, as ur_robot_driver (relative: in the node's namespace)",
        read_only=f"{AT_START} (the action server is made)",
    )
    action_monitor_rate: float = setting(
        20.0,
        "FollowJointTrajectory feedback rate (the JTC's action_monitor_rate); tolerances are checked every cycle",
        unit="Hz",
        low=1.0,
        high=500.0,
        read_only=f"{AT_START} (the action server is made)",
    )
    stop_acceleration: float = setting(
        10.0,
        "Smooth stop (a canceled or failed goal): acceleration bound per joint, at most acceleration_limit; a joint "
        "already accelerating harder keeps its acceleration as the bound",
        unit="rad/s^2",
        low=0.1,
        high=1000.0,
        read_only=SAFETY,
    )
    stop_jerk: float = setting(
        200.0, "Smooth stop: jerk bound per joint", unit="rad/s^3", low=1.0, high=100000.0, read_only=SAFETY
    )
    position_disturbance: tuple[float, ...] = setting(
        (0.0,) * 6,
        "Simulated disturbance: added to the measured joint positions (joint_states, the action's actual state), as "
        "a push the mock's ideal servo does not correct; the commanded motion and the simulated tray are unchanged",
        unit="rad",
        low=-0.5,
        high=0.5,
    )
    fast_mode: bool = setting(
        False,
        "Run on simulated time, publishing /clock, faster than real time",
        read_only=f"{AT_START} (the driver's clock)",
    )
    fast_mode_steps_per_tick: int = setting(
        10, "Fast mode: controller periods per 2 ms of wall time (1 is real time)", low=1, high=100
    )
    reject_friction_violations: bool = setting(
        True,
        "Reject trajectories that break the Coulomb cone of an object on the simulated tray",
        read_only=SAFETY,
    )
    friction_tolerance: float = setting(
        1e-3, "Friction check: margin allowed below 0", unit="m/s^2", low=0.0, high=1.0, read_only=SAFETY
    )
    simulate_workcell: bool = setting(
        True, "Run the simulated tray, objects and contact microphone", read_only=f"{AT_START} (the simulation is made)"
    )
    vibration_normal_gain: float = setting(
        0.35,
        "Normal vibration amplitude at 1 m/s",
        unit="g",
        low=0.0,
        high=10.0,
        read_only=f"{AT_START} (the simulation is made)",
    )
    vibration_tangential_gain: float = setting(
        0.0,
        "Tangential vibration amplitude at 1 m/s",
        unit="g",
        low=0.0,
        high=10.0,
        read_only=f"{AT_START} (the simulation is made)",
    )
    vibration_exponent: float = setting(
        1.5, "Vibration amplitude ~ speed^exponent", low=0.0, high=5.0, read_only=f"{AT_START} (the simulation is made)"
    )
    kinetic_ratio: float = setting(
        0.8,
        "mu_k / mu_s of every object",
        low=0.0,
        high=1.0,
        low_exclusive=True,
        read_only=f"{AT_START} (the simulation is made)",
    )
    physics_rate: float = setting(
        2000.0,
        "Tray physics rate",
        unit="Hz",
        low=1000.0,
        high=100000.0,
        read_only=f"{AT_START} (the simulation is made)",
    )
    contact_mic_config: str = setting(
        "",
        "Contact microphone YAML; empty: the package's contact_mic.yaml",
        read_only=f"{AT_START} (the simulation is made)",
    )
    audio_seed: int = setting(
        0,
        "Seed of the synthetic microphone's noise",
        low=0,
        high=2**31 - 1,
        read_only=f"{AT_START} (the simulation is made)",
    )
    audio_chunk_frames: int = setting(
        1024, "Frames per AudioChunk", low=512, high=2048, read_only=f"{AT_START} (the simulation is made)"
    )
    audio_topic: str = setting(
        "mock/contact_mic",
        "Synthetic microphone topic (relative: in the node's namespace)",
        read_only=f"{AT_START} (the publisher is made)",
    )
    truth_rate: float = setting(
        50.0, "mock/object_truth rate", unit="Hz", low=0.1, high=1000.0, read_only=f"{AT_START} (the timer is made)"
    )
    tf_publish_rate: float = setting(
        50.0,
        "tf rate of the arm's links, from the last joint state (robot_state_publisher's publish_frequency)",
        unit="Hz",
        low=0.1,
        high=1000.0,
        read_only=f"{AT_START} (the timer is made)",
    )


class MockUR5eDriver(Node):
    def __init__(self):
        super().__init__("mock_ur5e_driver")
        self._parser = TrajectoryParser()  # first: it imports while this node sets up
        try:
            self.parameters = SettingsParameters(self, DriverSettings)
        except BadParameters:
            self._parser.close()
            raise
        settings = self.parameters.settings
        config_path, initial, rate = settings.robot_config, settings.initial_positions, settings.publish_rate
        check_limits, acceleration_limit = settings.check_joint_limits, settings.acceleration_limit
        trajectory_topic, joint_states_topic = settings.trajectory_topic, settings.joint_states_topic

        config = RobotConfig.load(config_path or DEFAULT_ROBOT_CONFIG)
        accelerations = acceleration_limit * np.ones(len(config.joint_names))
        limits = (
            (config.position_lower, config.position_upper, config.velocity_limit, accelerations)
            if check_limits
            else (None,) * 4
        )
        self.arm = MockArm(config.joint_names, initial, *limits)
        self._acceleration_limit = acceleration_limit
        self._period_ns = int(round(1e9 / rate))
        self._grid_origin_ns: int | None = None  # real time: stamps are origin + k periods
        self._last_tick = -1
        self._fast = settings.fast_mode
        # Simulated time starts at 1000 s (0 reads as 'unset' to ROS time users).
        self._sim_ns = 1_000_000_000_000
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self._state_pub = self.create_publisher(JointState, joint_states_topic, reliable)
        # The controller cycle's timers in a group of their own (on a multi-threaded executor a 500 Hz timer
        # sharing a group with the subscription and services keeps them waiting); the services take the arm's
        # lock where they touch what the cycle steps.
        self._control_group = MutuallyExclusiveCallbackGroup()
        self.robot = TrayRobot(config)
        self._robot_state = RobotStateBroadcaster(
            self, urdf_xml(config), self.robot.model, settings.tf_publish_rate, self._control_group
        )
        # Received trajectories (CDR bytes, arrival ns) for the worker thread, and how many it has still to finish.
        self._inbox: queue.Queue = queue.Queue()
        self._waiting = 0
        self._waiting_lock = threading.Lock()
        self._lead_ns = self._period_ns if self._fast else int(VALIDATION_LEAD * 1e9)
        trajectories = self.create_subscription(
            JointTrajectory, trajectory_topic, self._on_trajectory_message, reliable, raw=True
        )

        self._disturbance = np.zeros(len(config.joint_names))
        self.parameters.on_change(self._take_disturbance)
        self._take_disturbance(settings, {"position_disturbance"})
        self.follow_joint_trajectory = FollowJointTrajectoryServer(self, settings.action_monitor_rate)
        # The action on a node of its own in this process (its name resolved here, remaps applied), spun by a
        # multi-threaded executor in its own thread, its callbacks in a reentrant group: a goal's checks and a
        # running goal's loop never wait for each other, and the 500 Hz timer keeps this node's single-threaded
        # executor (rclpy's multi-threaded one costs the timer ~20 % more CPU per state; measured, bench/).
        self._action_node = Node(
            f"{self.get_name()}_follow_joint_trajectory",
            namespace=self.get_namespace(),
            context=self.context,
            use_global_arguments=False,
            start_parameter_services=False,
        )
        self._action_server = ActionServer(
            self._action_node,
            FollowJointTrajectory,
            self.resolve_topic_name(settings.follow_joint_trajectory_action),
            **self.follow_joint_trajectory.callbacks(),
            callback_group=ReentrantCallbackGroup(),
        )
        action_executor = MultiThreadedExecutor(num_threads=3, context=self.context)
        action_executor.add_node(self._action_node)
        self._action_spin = SpinThread(action_executor, "action")

        self._friction_check = settings.reject_friction_violations
        self._friction_tolerance = settings.friction_tolerance
        self.add_pre_set_parameters_callback(self._warn_of_read_only_changes)
        self.workcell = None
        if settings.simulate_workcell:
            self._start_workcell(config, settings, reliable)
        if self._fast:
            # /clock is global by ROS convention: every node of the domain on use_sim_time follows it.
            self._clock_pub = self.create_publisher(
                Clock, "/clock", QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
            )
            self.create_timer(
                0.002,
                lambda: self._fast_tick(self.parameters.settings.fast_mode_steps_per_tick),
                callback_group=self._control_group,
            )
        else:
            self._control_timer = self.create_timer(1.0 / rate, self._control_tick, callback_group=self._control_group)
        self._checker = threading.Thread(target=self._check_trajectories, name="trajectory checks", daemon=True)
        self._checker.start()
        self._parser.wait_ready()
        # Times handed to the arm are seconds since this epoch, so float64 keeps ns resolution. The workcell
        # starts at 0 s: set last, or its first step simulates the whole start-up.
        self._epoch_ns = self._now_ns()
        if self.workcell and not self._checks_friction():
            self.get_logger().warn(
                "friction check OFF (reject_friction_violations false): motions that slide objects off the simulated "
                "tray are executed"
            )
        self.get_logger().info(
            f"mock {config.name} driver up: {self._state_pub.topic_name} at {rate:.0f} Hz, trajectories on "
            f"{trajectories.topic_name}, goals on {self.resolve_topic_name(settings.follow_joint_trajectory_action)}"
            + (", simulated workcell on" if self.workcell else "")
            + (", fast mode on simulated time (/clock)" if self._fast else "")
            + (", friction check on" if self.workcell and self._checks_friction() else "")
        )

    def _now_ns(self) -> int:
        """The driver's clock: wall (ROS) time, or the simulated time in fast mode."""
        return self._sim_ns if self._fast else self.get_clock().now().nanoseconds

    def _fast_tick(self, steps: int) -> None:
        if self._waiting:
            return  # simulated time waits for the checks of a trajectory (a JTC takes it within one cycle)
        self._clock_pub.publish(Clock(clock=nanoseconds_to_time(self._sim_ns + steps * self._period_ns)))
        for _ in range(steps):
            self._sim_ns += self._period_ns
            self._publish_state(self._sim_ns)

    def _control_tick(self) -> None:
        """Real time: publish the state of this controller cycle, stamped with the cycle's scheduled time.

        The timer keeps its schedule (a cycle the machine was too busy for is skipped), so the
        stamps lie on a 2 ms grid, late callbacks included.
        """
        scheduled_ns = self._now_ns() + self._control_timer.time_until_next_call() - self._period_ns
        if self._grid_origin_ns is None:
            self._grid_origin_ns = scheduled_ns
        tick = round((scheduled_ns - self._grid_origin_ns) / self._period_ns)  # to the grid: two clock reads
        if tick > self._last_tick:
            self._last_tick = tick
            self._publish_state(self._grid_origin_ns + tick * self._period_ns)

    # For the FollowJointTrajectory server ----------------------------------------------------
    def now_ns(self) -> int:
        return self._now_ns()

    def driver_seconds(self) -> float:
        """The driver's clock in s since its epoch (the arm's time base)."""
        return self._seconds(self._now_ns())

    def seconds_to_ns(self, seconds: float) -> int:
        return self._epoch_ns + int(round(seconds * 1e9))

    @property
    def lead_s(self) -> float:
        """How far ahead of now a trajectory installed now can take over (s)."""
        return 2 * self._lead_ns * 1e-9

    def stop_limits(self, hardest: bool = False) -> tuple[float, float]:
        """(acceleration, jerk) bounds of the smooth stop: never above the driver's acceleration limit.

        hardest: the driver's acceleration limit, reached in one cycle (a stop the gentle bounds cannot make).
        """
        if hardest:
            return self._acceleration_limit, 1e4
        settings = self.parameters.settings
        return min(settings.stop_acceleration, self._acceleration_limit), settings.stop_jerk

    def _take_disturbance(self, settings: DriverSettings, names: set[str]) -> None:
        if "position_disturbance" in names:
            disturbance = np.asarray(settings.position_disturbance, dtype=float)
            if disturbance.shape != self._disturbance.shape:
                self.get_logger().error(
                    f"position_disturbance needs {len(self._disturbance)} values, got {len(disturbance)}: ignored"
                )
                return
            self._disturbance = disturbance

    def _warn_of_read_only_changes(self, parameters: list) -> list:
        """Pre-set callback: a run-time attempt on a read-only (safety) parameter is refused by rclpy; say so."""
        for parameter in parameters:
            if self.has_parameter(parameter.name) and self.describe_parameter(parameter.name).read_only:
                self.get_logger().warn(
                    f"refused a run-time change of {parameter.name} to {parameter.value!r}: it is read-only "
                    "(set it at start-up); rclpy does not tell who asked"
                )
        return parameters

    def _start_workcell(self, config, settings: DriverSettings, reliable) -> None:
        vibration = VibrationModel(
            normal_gain=settings.vibration_normal_gain,
            tangential_gain=settings.vibration_tangential_gain,
            exponent=settings.vibration_exponent,
        )
        self.workcell = WorkcellSimulation(
            self.robot,
            self.arm,
            start_time=0.0,
            vibration=vibration,
            kinetic_ratio=settings.kinetic_ratio,
            physics_rate=settings.physics_rate,
            mic_config=ContactMicConfig.load(settings.contact_mic_config or CONFIG_DIR / "contact_mic.yaml"),
            seed=settings.audio_seed,
            history_rate=100.0,
        )
        self._chunk_frames = settings.audio_chunk_frames
        self._audio_pub = self.create_publisher(AudioChunk, settings.audio_topic, qos_profile_sensor_data)
        self._truth_pub = self.create_publisher(ObjectTruth, "mock/object_truth", reliable)
        self._onset_pub = self.create_publisher(SlipEvent, "mock/slip_onsets", reliable)
        self._object_markers_pub = self.create_publisher(MarkerArray, MARKERS_TOPIC, LATCHED)
        self._onsets_sent: list[int] = []  # slip onsets already published, per object
        self.create_service(SetObjects, "mock/set_objects", self._on_set_objects)
        self.create_service(Trigger, "mock/reset_objects", self._on_reset_objects)
        self.create_timer(1.0 / settings.truth_rate, self._publish_truth, callback_group=self._control_group)
        # The oracle: the simulator's own alpha_true(v) (simulation only), latched like the trainer's models.
        self._oracle_pub = self.create_publisher(FrictionModel, "friction_model", LATCHED)
        speeds, alphas = sim_truth_curve(vibration)
        oracle = FrictionModel(name=SIM_TRUTH_NAME, version=1, material="simulated", mu_s=SIM_TRUTH_MU_S)
        oracle.speeds, oracle.alphas = speeds.tolist(), alphas.tolist()
        self._oracle_pub.publish(oracle)

    # Driver interface ---------------------------------------------------------------------------
    def _seconds(self, nanoseconds: int) -> float:
        return (nanoseconds - self._epoch_ns) * 1e-9

    def _stamp(self, seconds: float):
        return nanoseconds_to_time(self._epoch_ns + int(round(seconds * 1e9)))

    def _reject(self, reason: str) -> None:
        self.get_logger().error(f"trajectory rejected: {reason}")

    def _on_trajectory_message(self, raw: bytes) -> None:
        """Executor thread: queue the message's bytes for the worker thread (refused unread when too big)."""
        received_ns = self._now_ns()
        if len(raw) > MAX_TRAJECTORY_BYTES:
            self._reject(
                f"a message of {len(raw) / 1e6:.1f} MB; at most {MAX_TRAJECTORY_BYTES / 1e6:.1f} MB "
                f"(about {MAX_TRAJECTORY_POINTS} points of 6 joints) is accepted"
            )
            return
        with self._waiting_lock:
            if self._waiting >= MAX_WAITING_TRAJECTORIES:
                self._reject(f"{self._waiting} trajectories are still being checked")
                return
            self._waiting += 1
        self._inbox.put((raw, received_ns))

    def _check_trajectories(self) -> None:
        """Worker thread: parse, check and accept the queued trajectories in order, until a None."""
        while (item := self._inbox.get()) is not None:
            try:
                self._accept(*item)
            except TrajectoryRejected as rejection:
                self._reject(str(rejection))
            except Exception as error:  # noqa: BLE001 - a failed check refuses the trajectory, the driver goes on
                self.get_logger().error(f"trajectory rejected: the checks failed ({error!r})")
            finally:
                with self._waiting_lock:
                    self._waiting -= 1

    def _accept(self, raw: bytes, received_ns: int) -> None:
        """Check the trajectory as executed from the arm's state at its takeover, then hand it to the arm."""
        stamp_ns, trajectory = parse_trajectory(raw) if len(raw) <= IN_PROCESS_PARSE_BYTES else self._parser.parse(raw)
        self.take_over(stamp_ns, trajectory, received_ns)

    def take_over(
        self, stamp_ns: int, trajectory, received_ns: int, owner: int | None = None, check_friction: bool = True
    ):
        """Check `trajectory` (header.stamp `stamp_ns`, 0: unstamped) as executed from the arm's state at its
        takeover and install it; the Takeover, or TrajectoryRejected with the reason.

        The one path of the topic (owner None) and of the action's goals and smooth stops (owner: the
        goal's key; a stop skips the friction check: stopping is what the arm must be able to do).
        Any trajectory installed preempts a running goal of another owner.
        """
        with self._waiting_lock:
            self._waiting += 1  # fast mode: simulated time waits for the checks
        try:
            takeover = self._take_over(stamp_ns, trajectory, received_ns, check_friction)
        finally:
            with self._waiting_lock:
                self._waiting -= 1
        self.follow_joint_trajectory.replaced(owner)
        return takeover

    def _take_over(self, stamp_ns: int, trajectory, received_ns: int, check_friction: bool):
        validate(trajectory, self.arm.joint_names)
        if stamp_ns > 0 and stamp_ns + int(trajectory.duration * 1e9) < received_ns:
            raise TrajectoryRejected(
                f"trajectory already over: it starts {(received_ns - stamp_ns) * 1e-9:.3f} s ago and lasts "
                f"{trajectory.duration:.3f} s"
            )
        lead_ns = self._lead_ns
        for _ in range(3):
            began_ns = self._now_ns()
            takeover_ns = max(stamp_ns, began_ns + lead_ns)
            start_ns = stamp_ns if stamp_ns > 0 else takeover_ns  # unstamped: it starts when it takes over
            prepared = self.arm.prepare(trajectory, self._seconds(start_ns), self._seconds(takeover_ns))
            if check_friction and self.workcell is not None and self._checks_friction():
                self._check_friction(prepared.executed)
            if self.arm.commit(prepared):
                late = ""
                if takeover_ns > start_ns:
                    late = f", taking over {(takeover_ns - start_ns) * 1e-9:.3f} s after its start"
                self.get_logger().info(
                    f"executing a trajectory of {len(trajectory.times)} points over {trajectory.duration:.3f} s, "
                    f"starting in {(start_ns - received_ns) * 1e-9:+.3f} s{late} (checked in "
                    f"{(self._now_ns() - received_ns) * 1e-9:.3f} s)"
                )
                return prepared
            lead_ns = 2 * (self._now_ns() - began_ns) + self._lead_ns  # the checks took longer than the lead
        raise TrajectoryRejected("its checks could not keep ahead of the controller's clock (machine overloaded)")

    def _checks_friction(self) -> bool:
        return bool(self._friction_check)

    def _check_friction(self, executed) -> None:
        """TrajectoryRejected if `executed` (from its takeover, arm joint order) slides an object on the tray."""
        physics = self.workcell.physics
        with self.arm.lock:  # the physics steps while the arm reports
            on_tray = [
                TransportedObject(o.name, (*physics.position[j], physics.height[j]), o.mu_s, o.mass)
                for j, o in enumerate(self.workcell.objects)
                if not physics.fallen[j]
            ]
        try:
            check_executed_friction(self.robot, executed, on_tray, tolerance=self._friction_tolerance)
        except TrajectoryRejected as rejection:
            raise TrajectoryRejected(f"{rejection} (reject_friction_violations is on)") from None

    def _publish_state(self, stamp_ns: int) -> None:
        t = self._seconds(stamp_ns)
        q, qd, _ = self.arm.report(t)  # advances the workcell too
        q = q + self._disturbance  # what is measured
        msg = JointState()
        msg.header.stamp = nanoseconds_to_time(stamp_ns)
        msg.name = list(self.arm.joint_names)
        msg.position = q.tolist()
        msg.velocity = qd.tolist()
        self._state_pub.publish(msg)
        self._robot_state.on_state(stamp_ns, q)
        self.follow_joint_trajectory.on_state(t, q, qd)
        if self.workcell is not None:
            with self.arm.lock:  # the objects may be set meanwhile (mock/set_objects)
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
        objects = self.workcell.objects
        ratios = object_demand_at(self.robot, q, qd, qdd, objects, t).ratios_by_name
        # score inf: ground truth, not a detection
        return slip_event_msg(motion, stamp_ns, stamp_ns, state, objects[index], math.inf, ratios)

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
        centroids = np.column_stack([physics.position, physics.height])
        self._object_markers_pub.publish(
            object_markers(msg.header.stamp, msg.names, centroids, msg.sliding, msg.fell_off)
        )

    def _on_set_objects(self, request: SetObjects.Request, response: SetObjects.Response) -> SetObjects.Response:
        objects = [transport_object_from_msg(o) for o in request.objects]
        try:
            check_objects(objects, self.robot.tray_radius)
        except RequestError as error:
            response.success, response.message = False, str(error)
            return response
        with self.arm.lock:  # not while the controller cycle steps the physics
            self.workcell.set_objects(objects)
            self._onsets_sent = [0] * len(objects)
        response.success, response.message = True, f"{len(objects)} objects on the tray"
        self.get_logger().info(response.message + ": " + ", ".join(o.name for o in objects))
        return response

    def _on_reset_objects(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        with self.arm.lock:
            self.workcell.set_objects(self.workcell.objects)
            self._onsets_sent = [0] * len(self.workcell.objects)
        response.success, response.message = True, "objects back at their set positions, at rest"
        return response

    def destroy_node(self) -> None:
        # The action's entities are freed only once no thread waits on them or runs their callbacks (a goal's
        # loop ends within a monitor period of the shutdown); else they are left to the process's exit.
        if self._action_spin.stop():
            self._action_server.destroy()
            self._action_node.destroy_node()
        self._inbox.put(None)
        self._checker.join(timeout=10)
        self._parser.close()
        super().destroy_node()


def main(args=None):
    if sys.argv[1:2] == [PARSER_FLAG]:
        serve_trajectory_parsing()
        return
    run_node(MockUR5eDriver, args)


if __name__ == "__main__":
    main()
