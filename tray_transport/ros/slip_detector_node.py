"""slip_detector_node: hears the first slip of each execution and publishes it on slip_events.

Listens to the contact microphone (AudioChunk on `audio_topic`), joint_states, the objects on
the tray (latched `tray_objects`, TrayObjects) and the trajectories sent to the controller: on
its topic, or announced on `~/executions` by whoever sends them through its
FollowJointTrajectory action (the transport executor, the collector). A trajectory is known by
its points (tray_transport.hearing.calibration.trajectory_key).

Calibration (`~/calibrate`, std_srvs/SetBool: true starts, false stops): each object-free
execution's audio is stored under `data_dir` as soon as it ends, twice: for its trajectory's
reference (tray_transport.hearing.calibration.ReferenceStore: a calibration interrupted by a
crash goes on where it stopped) and, with the executed motion, for the motion calibration
(tray_transport.hearing.execution_store: `data_dir/motion_calibration/`, kept across
calibrations). Stopping builds each trajectory's reference, then the motion calibration from
every kept execution (tray_transport.hearing.motion_calibration) in a worker process (tens of
seconds for tens of executions: the node keeps hearing meanwhile; the answer says it is being
built, the log and /diagnostics' motion_calibration when it is in use), written atomically to
`data_dir/slip_calibration.npz` and loaded at start-up. Too few executions for it (4 of 2 or
more motions): a warning, the references still built; the call succeeds if either was built.

Listening (tray_transport.hearing.execution_listener), for each execution accepted:
- a trajectory with a reference: its bins are scored causally (tray_transport.hearing.onset.StreamingOnset);
  the first onset before the planned peak speed is the event, of the configured object, alpha =
  its demand ratio ||t|| / (mu_s s) at the onset, background "rehearsed", confidence 1 - exp(-score / threshold);
- otherwise, with a motion calibration: the streaming slip detector over the executed motion with
  the objects on tray_objects (the configured object while none are), its gain estimate carried
  from one execution to the next; the event is of the object with the highest demand ratio
  ||t|| / (mu_s s) at the onset, alpha = that ratio, object_names and demand_ratios every object's
  (+inf: lifted), background "motion", the detector's confidence and score;
- otherwise it is not listened to (an info line says so).
Each event is also drawn on `markers` (latched, the last 100): where its object was, in `base`.
The SlipEvent: header stamp = the nearest joint_states stamp, that joint state, the executed
motion's tray velocity and acceleration at the onset (base frame), score, the sliding object
(object_name, material, mu_s), alpha, confidence, object_names, demand_ratios, background.

slip_events is reliable and transient local: the last `slip_event_history` events are kept
and sent to a subscriber that (re)joins, so a trainer restarted while this node stays up gets
the events it missed (it skips those it has logged); volatile subscribers get only new ones.

Bad input is dropped with a rate-limited warning (tray_transport.hearing.stream_check.AudioStreamCheck,
tray_transport.model.joint_state.JointStateCheck, tray_transport.model.trajectory.validate): chunks of
another sample rate or channel count, empty, ragged or non-finite, out of order or
repeated; joint states without the UR joints, non-finite or out of order; trajectories the
controller would refuse (validate with the robot's joint and velocity limits) and those
there is nothing to listen to in (tray_transport.hearing.onset.listening_bins: a motion shorter
than one 2 ms bin, such as a single point at t = 0, or longer than `max_execution_s`). An
audio dropout (a jump in first_sample_index of at most MAX_AUDIO_GAP_S of audio) is heard
as silence while detecting and discards that execution during calibration; a restarted
capture (the index starts again, or jumps further ahead than that) ends the execution being
listened to. The last `recent_audio_s` of audio are kept, bounded in frames whatever the
chunk sizes (tray_transport.hearing.stream_check.RecentAudio), for executions registered late.

Names are relative, resolved in the node's namespace (`-r __ns:=/cell1`: /cell1/slip_events,
/cell1/slip_detector/calibrate, ...); /diagnostics is global, by ROS convention (the
aggregator reads it; each status names its node). The parameters are SlipDetectorSettings
(tray_transport.ros.parameters); the object (object_name, material, mu_s), max_execution_s and
threshold_margin are settable at run time, the others are read-only with the reason.

What it hears goes to /diagnostics (diagnostic_msgs/DiagnosticArray) every `report_period`:
counts of audio chunks, missing frames, capture restarts, refused chunks, joint states,
trajectories listened to and ignored, executions heard by the motion model and slip events
since start, the motion calibration in use (or being built), the objects on the tray, the
seconds of audio kept and the seconds since the last chunk; the status is WARN while no audio has arrived for
AUDIO_TIMEOUT (a microphone that is down or not matched) or frames went missing since the
last report.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from collections import deque
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool
from trajectory_msgs.msg import JointTrajectory
from tray_transport_interfaces.msg import AudioChunk, SlipEvent, TrayObjects
from visualization_msgs.msg import MarkerArray

from tray_transport.hearing.calibration import (
    BuildOutcome,
    CalibrationExecution,
    ReferenceStore,
    align_to_motion,
    trajectory_key,
)
from tray_transport.hearing.execution_listener import (
    MOTION_LEAD_S,
    MOTION_TAIL_S,
    HeardOnset,
    MotionHearing,
    MotionListener,
    RehearsedListener,
)
from tray_transport.hearing.execution_store import (
    DEFAULT_MAX_EXECUTIONS,
    MIN_EXECUTIONS,
    BackgroundBuild,
    MotionExecutionStore,
    StoredExecution,
)
from tray_transport.hearing.motion_calibration import CalibrationError
from tray_transport.hearing.motion_state import MotionStates, object_demand_at
from tray_transport.hearing.onset import check_listenable, listening_bins
from tray_transport.hearing.stream_check import AudioStreamCheck, BadAudio, RecentAudio
from tray_transport.model.description import RobotConfig
from tray_transport.model.joint_state import BadJointState, JointStateCheck
from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import TrayRobot
from tray_transport.model.trajectory import (
    MAX_TRAJECTORY_DURATION,
    JointTrajectoryData,
    TrajectoryRejected,
    sample,
    validate,
)
from tray_transport.physics.tray_motion import robot_tray_motion, tray_speeds
from tray_transport.planning.request import RequestError, check_objects
from tray_transport.resources import DEFAULT_ROBOT_CONFIG
from tray_transport.ros.conversions import (
    slip_event_msg,
    time_to_nanoseconds,
    trajectory_from_msg,
    transport_object_from_msg,
)
from tray_transport.ros.draining import create_draining_subscription
from tray_transport.ros.markers import MARKERS_TOPIC, slip_onset_markers
from tray_transport.ros.parameters import FIXED_AT_START, SettingsParameters, setting
from tray_transport.ros.qos import DEFAULT_SLIP_EVENT_HISTORY, LATCHED, SLIP_EVENTS_TOPIC, slip_events_publisher_qos
from tray_transport.ros.runner import events_executor, run_node

BIN = 0.002  # s, one controller step
MAX_RUNS = 8  # executions listened to at once (waiting for their audio)
LEAD = 0.1  # s of audio before a motion's start its rehearsed reference hears
REHEARSED_TAIL = 0.05  # s of audio after a motion's end its rehearsed reference hears
JOINT_STATE_TIMEOUT = 0.5  # s: a trajectory sent after /joint_states stalled for longer is ignored
AUDIO_TIMEOUT = 2.0  # s without an AudioChunk before /diagnostics reports the microphone unheard
MAX_ONSET_MARKERS = 100  # the last heard onsets drawn on `markers`


def key_of(msg: JointTrajectory) -> str:
    """The trajectory's calibration key (tray_transport.hearing.calibration.trajectory_key)."""
    return trajectory_key(
        msg.joint_names,
        [p.positions for p in msg.points],
        [(p.time_from_start.sec, p.time_from_start.nanosec) for p in msg.points],
    )


@dataclasses.dataclass(eq=False)
class Execution:
    """An execution being listened to: the motion as executed, and its audio as it arrives."""

    key: str  # the trajectory's calibration key
    start_ns: int  # ROS time of the motion start
    trajectory: JointTrajectoryData  # as executed, from the arm's state at the takeover
    bin_times: np.ndarray  # s from the motion start
    until: float  # s: onsets are looked for before this time
    objects: tuple[TransportedObject, ...] = ()  # on the tray when it was registered
    hearing: MotionHearing | None = None  # the motion model it may be heard with (None: rehearsed or none)
    states: MotionStates | None = None  # its motion on the motion model's bins, with the objects
    # Calibrating: its chunks within LEAD and REHEARSED_TAIL of the motion (the reference's), all of them (the
    # motion model's), and the motion start's sample index as the first chunk of each gave it.
    audio: list[tuple[int, np.ndarray]] = dataclasses.field(default_factory=list)
    motion_audio: list[tuple[int, np.ndarray]] = dataclasses.field(default_factory=list)
    motion_index: int | None = None  # audio sample index of the motion start, once heard
    motion_audio_index: int | None = None
    sample_rate: int | None = None  # Hz, once heard
    listener: RehearsedListener | MotionListener | None = None  # detecting: once audio arrived
    heard_from_start: bool = False  # a chunk has been delivered (a motion listener starts only at the first)
    frames_missing: int = 0  # audio frames that went missing while it ran

    def in_rehearsal_window(self, stamp: int, frames: int, fs: int) -> bool:
        """Whether a chunk (stamp ns of its first frame) lies where a rehearsed reference listens."""
        ends = stamp + frames * 1e9 / fs
        return ends >= self.start_ns - int(LEAD * 1e9) and stamp <= self.start_ns + int(
            (self.trajectory.duration + REHEARSED_TAIL) * 1e9
        )


AT_START = FIXED_AT_START
OBJECT_FIELDS = ("object_name", "material", "mu_s")  # the object on the tray, for the SlipEvents


@dataclasses.dataclass
class SlipDetectorSettings:
    """slip_detector's parameters (config/slip_detector.yaml overrides the defaults)."""

    audio_topic: str = setting(
        "audio/contact_mic",
        "Contact microphone AudioChunk topic (relative: in the node's namespace)",
        read_only=f"{AT_START} (the subscription is made)",
    )
    trajectory_topic: str = setting(
        "scaled_joint_trajectory_controller/joint_trajectory",
        "Executed trajectories, as ur_robot_driver's controller takes them (relative: in the node's namespace)",
        read_only=f"{AT_START} (the subscription is made)",
    )
    execution_topic: str = setting(
        "~/executions",
        "Trajectories sent through the controller's FollowJointTrajectory action, announced here by their sender "
        "(the action publishes them nowhere); listened to as those on trajectory_topic",
        read_only=f"{AT_START} (the subscription is made)",
    )
    # The object on the tray may change between executions: these three can be set at run time.
    object_name: str = setting("object", "Name of the object on the tray (for SlipEvent)")
    material: str = setting("", "Its material")
    mu_s: float = setting(
        0.21, "Its static friction coefficient (alpha = ||t|| / (mu_s s))", low=0.0, high=2.0, low_exclusive=True
    )
    slip_event_history: int = setting(
        DEFAULT_SLIP_EVENT_HISTORY,
        "Slip events kept for (re)joining subscribers such as a restarted trainer",
        low=1,
        high=1_000_000,
        read_only=f"{AT_START} (the publisher's QoS depth)",
    )
    report_period: float = setting(
        1.0,
        "Time between diagnostics reports of what is heard",
        unit="s",
        low=0.01,
        high=3600.0,
        read_only=f"{AT_START} (the timer is made)",
    )
    sample_rate: int = setting(
        44100,
        "Expected sample rate of the microphone",
        unit="Hz",
        low=1,
        high=1_000_000,
        read_only=f"{AT_START} (the audio check and the audio kept are sized)",
    )
    channels: int = setting(
        0,
        "Expected channel count (0: any; the first channel is used)",
        low=0,
        high=64,
        read_only=f"{AT_START} (the audio check is made)",
    )
    recent_audio_s: float = setting(
        9.0,
        "Newest audio kept for executions registered after their first chunks",
        unit="s",
        low=1.0,
        high=60.0,
        read_only=f"{AT_START} (the audio kept is sized)",
    )
    max_execution_s: float = setting(
        30.0, "Longer executions are not listened to", unit="s", low=0.1, high=MAX_TRAJECTORY_DURATION
    )
    threshold_margin: float = setting(
        1.0, "Added to the largest calibration score (references built from then on)", unit="z", low=0.0, high=100.0
    )
    max_calibration_executions: int = setting(
        DEFAULT_MAX_EXECUTIONS,
        "Object-free executions kept for the motion calibration: the newest; older ones are removed as new ones come",
        low=MIN_EXECUTIONS,
        high=100_000,
        read_only=f"{AT_START} (the store is made)",
    )
    data_dir: str = setting(
        "~/.ros/tray_transport/noise",
        "Noise references and calibration executions ('~' is expanded)",
        read_only=f"{AT_START} (the references are loaded, the calibration folder is made)",
    )
    robot_config: str = setting(
        "", "Robot config YAML; empty: the package's ur5e.yaml", read_only=f"{AT_START} (the robot model is built)"
    )


class SlipDetectorNode(Node):
    def __init__(self):
        super().__init__("slip_detector")
        self.parameters = SettingsParameters(self, SlipDetectorSettings)
        settings = self.parameters.settings
        self.object = TransportedObject(
            name=settings.object_name, centroid=(0.0, 0.0, 0.0), material=settings.material, mu_s=settings.mu_s
        )
        audio_topic, sample_rate, channels = settings.audio_topic, settings.sample_rate, settings.channels
        self.audio_topic = self.resolve_topic_name(audio_topic)
        self.max_execution_s = settings.max_execution_s
        self.margin = settings.threshold_margin
        self.data_dir = Path(settings.data_dir).expanduser()
        config = RobotConfig.load(settings.robot_config or DEFAULT_ROBOT_CONFIG)
        self.robot = TrayRobot(config)
        self._audio_check = AudioStreamCheck(sample_rate, channels)
        self._joint_state_check = JointStateCheck(self.robot.joint_names, JOINT_STATE_TIMEOUT)
        self._joint_state_arrival = -float("inf")  # time.monotonic() of the last accepted /joint_states
        self._audio_arrival = -float("inf")  # time.monotonic() of the last accepted AudioChunk
        # Counts since start, for /diagnostics (and audio_frames_missing as of the last report).
        self._counts = dict.fromkeys(
            (
                "audio_chunks",
                "audio_frames_missing",
                "audio_restarts",
                "audio_chunks_refused",
                "joint_states",
                "trajectories",
                "trajectories_ignored",
                "motion_executions_heard",
                "slip_events",
            ),
            0,
        )
        self._frames_missing_reported = 0
        self.references = ReferenceStore(self.data_dir)
        self.motion_executions = MotionExecutionStore(self.data_dir, settings.max_calibration_executions)
        self._objects: tuple[TransportedObject, ...] = ()  # the latest tray_objects (empty: the configured object)
        self._builder = BackgroundBuild(self.motion_executions, settings.robot_config, self._on_built)

        self._lock = threading.Lock()
        self.parameters.on_change(self._on_settings)
        # The last seconds of audio: an execution registered after its first chunks were taken
        # (callbacks of different topics run in any order) is given them when it registers.
        self._audio = RecentAudio(sample_rate, settings.recent_audio_s)
        self._joint_states: deque = deque(maxlen=5000)  # (stamp ns, JointState)
        self._calibrating = False
        # Executions being listened to, oldest first: audio lags the trajectories, so the next one
        # may arrive before the previous one's audio is over; each is finished by audio time.
        self._runs: deque[Execution] = deque(maxlen=MAX_RUNS)
        self._detectors, skipped = self.references.load_references()
        for message in skipped:
            self.get_logger().warn(message)
        self._hearing: MotionHearing | None = None
        try:
            calibration = self.motion_executions.load()
        except CalibrationError as error:
            self.get_logger().warn(f"no motion calibration: {error}")
            calibration = None
        if calibration is not None:
            self._hearing = MotionHearing(calibration, self.robot)

        reliable = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        self._event_pub = self.create_publisher(
            SlipEvent, SLIP_EVENTS_TOPIC, slip_events_publisher_qos(settings.slip_event_history)
        )
        # The sliding object's place in `base` at each of the last onsets heard, for RViz (latched: all of them).
        self._onset_markers: deque = deque(maxlen=MAX_ONSET_MARKERS)
        self._markers_pub = self.create_publisher(MarkerArray, MARKERS_TOPIC, LATCHED)
        # Sensor-data QoS (best effort) with a deep queue: in fast mode ~250 chunks/s arrive.
        audio_qos = QoSProfile(depth=500, reliability=qos_profile_sensor_data.reliability)
        create_draining_subscription(self, AudioChunk, audio_topic, self._on_audio, audio_qos)
        # A wait-set executor visits every QoS event handler at each wake-up (~500 a second here), and the
        # node runs on one in tests that spin it in-process: the streams whose silence the diagnostics and
        # warnings report anyway (joint states, the project's own topics) go without the default
        # incompatible-QoS/type handlers; the audio, the controller's topic and slip_events keep theirs.
        quiet = SubscriptionEventCallbacks(use_default_callbacks=False)
        create_draining_subscription(
            self,
            JointState,
            "joint_states",
            self._on_joint_state,
            QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE),
            event_callbacks=quiet,
        )
        self.create_subscription(JointTrajectory, settings.trajectory_topic, self._on_trajectory, reliable)
        self.create_subscription(
            JointTrajectory, settings.execution_topic, self._on_trajectory, reliable, event_callbacks=quiet
        )
        self.create_subscription(
            TrayObjects,
            "tray_objects",
            self._on_tray_objects,
            LATCHED,
            event_callbacks=quiet,
        )
        self.create_service(SetBool, "~/calibrate", self._on_calibrate)
        # /diagnostics is global by ROS convention (diagnostic_aggregator reads it); statuses carry the node's name.
        self._diagnostics = self.create_publisher(
            DiagnosticArray, "/diagnostics", 10, event_callbacks=PublisherEventCallbacks(use_default_callbacks=False)
        )
        self.create_timer(settings.report_period, self._report)
        self.get_logger().info(
            f"slip detector up: {len(self._detectors)} calibrated trajectories, "
            f"{self._motion_calibration_status()}, audio on {self.audio_topic}"
        )

    def destroy_node(self) -> None:
        """A build under way is abandoned (its file is written whole or not at all)."""
        self._builder.shutdown()
        super().destroy_node()

    def kept_audio_seconds(self) -> float:
        """The audio held for executions registered late, s."""
        with self._lock:
            return self._audio.seconds

    def _on_settings(self, settings: SlipDetectorSettings, changed: set[str]) -> None:
        """A run-time change: the object on the tray, the longest execution listened to, the margin."""
        with self._lock:
            if changed & set(OBJECT_FIELDS):
                self.object = dataclasses.replace(
                    self.object, name=settings.object_name, material=settings.material, mu_s=settings.mu_s
                )
            self.max_execution_s = settings.max_execution_s
            self.margin = settings.threshold_margin

    def _on_calibrate(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        """true: record object-free executions from now on; false: build the references from them."""
        with self._lock:
            self._calibrating = request.data
        if request.data:
            waiting = sum(len(paths) for paths in self.references.pending_executions().values())
            response.success = True
            response.message = "calibrating: run the trajectories without objects" + (
                f" ({waiting} executions of an interrupted calibration kept)" if waiting else ""
            )
            return response
        results = self.references.build_pending(self.margin)
        with self._lock:
            self._detectors.update({r.key: r.reference for r in results if r.outcome is BuildOutcome.BUILT})
        references_built = bool(results) and all(r.outcome is BuildOutcome.BUILT for r in results)
        motion_building, motion_message = self._builder.request()
        if not motion_building:
            self.get_logger().warning(motion_message)
        response.success = references_built or motion_building
        response.message = "; ".join(r.message for r in results) or "no executions were recorded"
        response.message += f"; {motion_message}"
        self.get_logger().info(f"calibration: {response.message}")
        return response

    def _on_built(self, calibration, message: str, skipped: list[str]) -> None:
        """The builder's result (in its thread): the new calibration in use, or why there is none."""
        for line in skipped:
            self.get_logger().warning(line)
        if calibration is None:
            self.get_logger().warning(message)
            return
        with self._lock:
            self._hearing = MotionHearing(calibration, self.robot)
        self.get_logger().info(f"{message}; in use")

    def _motion_calibration_status(self) -> str:
        if self._builder.building:
            return "motion calibration being built"
        if self._hearing is None:
            return "no motion calibration"
        summary = self._hearing.calibration.summary
        return f"motion calibration of {summary.get('executions')} executions of {summary.get('motions')} motions"

    def _on_tray_objects(self, msg: TrayObjects) -> None:
        """The objects on the tray now (empty: the configured object), for the executions registered from now on."""
        objects = tuple(transport_object_from_msg(o) for o in msg.objects)
        try:
            check_objects(list(objects), self.robot.tray_radius)
        except RequestError as error:
            self.get_logger().warning(f"ignoring tray_objects: {error}", throttle_duration_sec=2.0)
            return
        with self._lock:
            self._objects = objects

    # Streams ----------------------------------------------------------------------------------
    def _on_joint_state(self, msg: JointState) -> None:
        stamp, arrival = time_to_nanoseconds(msg.header.stamp), time.monotonic()
        try:
            self._joint_state_check.check(stamp, msg.name, msg.position, msg.velocity, arrival)
        except BadJointState as error:
            self.get_logger().warning(f"ignoring a joint state: {error}", throttle_duration_sec=5.0)
            return
        with self._lock:
            self._joint_states.append((stamp, msg))
            self._joint_state_arrival = arrival
            self._counts["joint_states"] += 1

    def _report(self) -> None:
        with self._lock:
            values = dict(
                self._counts,
                executions_listened_to=len(self._runs),
                calibrated_trajectories=len(self._detectors),
                motion_calibration=self._motion_calibration_status(),
                objects_on_tray=len(self._objects),
                audio_kept_s=f"{self._audio.seconds:.3f}",
            )
            audio_age = time.monotonic() - self._audio_arrival
            newly_missing = self._counts["audio_frames_missing"] - self._frames_missing_reported
            self._frames_missing_reported = self._counts["audio_frames_missing"]
        status = DiagnosticStatus(name=f"{self.get_name()}: slip detection", hardware_id=self.audio_topic)
        if audio_age > AUDIO_TIMEOUT:
            status.level = DiagnosticStatus.WARN
            status.message = "no audio yet" if math.isinf(audio_age) else f"no audio for {audio_age:.1f} s"
        elif newly_missing:
            status.level, status.message = DiagnosticStatus.WARN, f"{newly_missing} audio frames missing"
        else:
            status.level, status.message = DiagnosticStatus.OK, "hearing"
        values["audio_age_s"] = "inf" if math.isinf(audio_age) else f"{audio_age:.3f}"
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        report = DiagnosticArray(status=[status])
        report.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics.publish(report)

    def _ignore_trajectory(self) -> None:
        with self._lock:
            self._counts["trajectories_ignored"] += 1

    def _on_trajectory(self, msg: JointTrajectory) -> None:
        # Each reason warns from its own line: rclpy throttles a warning per call site.
        robot = self.robot
        try:
            trajectory = trajectory_from_msg(msg)
            validate(trajectory, robot.joint_names)  # well-formed, at most MAX_TRAJECTORY_DURATION
            # The duration first: the limits are checked along the motion, at 500 Hz.
            check_listenable(trajectory.duration, BIN, self.max_execution_s)  # as executed: the same times
            validate(trajectory, robot.joint_names, robot.lower, robot.upper, robot.velocity_limit)  # as the controller
            trajectory = trajectory.reordered(robot.joint_names)
        except TrajectoryRejected as error:
            self.get_logger().warning(f"ignoring a trajectory: {error}", throttle_duration_sec=2.0)
            self._ignore_trajectory()
            return
        start_ns = time_to_nanoseconds(msg.header.stamp) or self.get_clock().now().nanoseconds
        with self._lock:
            q_start = self._joint_states[-1][1] if self._joint_states else None
            age = time.monotonic() - self._joint_state_arrival
        if q_start is None:
            self.get_logger().warning("ignoring a trajectory: no /joint_states yet", throttle_duration_sec=2.0)
            self._ignore_trajectory()
            return
        if age > JOINT_STATE_TIMEOUT:
            self.get_logger().warning(
                f"ignoring a trajectory: /joint_states stalled {age:.2f} s", throttle_duration_sec=2.0
            )
            self._ignore_trajectory()
            return
        index = [list(q_start.name).index(n) for n in robot.joint_names]
        executed = trajectory.with_start_state(np.asarray(q_start.position)[index])
        try:
            times, until = listening_bins(executed, lambda q, qd: tray_speeds(robot, q, qd), BIN, self.max_execution_s)
        except TrajectoryRejected as error:
            self.get_logger().warning(f"ignoring a trajectory: {error}", throttle_duration_sec=2.0)
            self._ignore_trajectory()
            return
        run = Execution(key_of(msg), start_ns, executed, times, until)
        with self._lock:
            run.objects = self._objects or (self.object,)
            rehearsed, calibrating = run.key in self._detectors, self._calibrating
            if not rehearsed and not calibrating:
                run.hearing = self._hearing
        if not (rehearsed or calibrating or run.hearing):
            self.get_logger().info(
                f"not listening to execution {run.key}: no rehearsed reference of it and no motion calibration "
                "(calibrate first)",
                throttle_duration_sec=10.0,
            )
        if run.hearing is not None:  # outside the lock: tens of ms of kinematics for a long motion
            run.states = run.hearing.states(executed, run.objects)
        with self._lock:
            self._counts["trajectories"] += 1
            if len(self._runs) == MAX_RUNS:
                self.get_logger().warning(f"no audio for execution {self._runs[0].key}: it is not listened to")
            self._runs.append(run)
            # Audio of this execution that was taken before the trajectory's callback ran.
            fs = self._audio.sample_rate
            for chunk in self._audio.ending_from(start_ns - int(MOTION_LEAD_S * 1e9)):
                if run not in self._runs:
                    break
                self._deliver(run, chunk.first_sample_index, chunk.stamp_ns, fs, chunk.samples, chunk.gap)

    def _on_audio(self, msg: AudioChunk) -> None:
        stamp, arrival = time_to_nanoseconds(msg.header.stamp), time.monotonic()
        try:
            chunk = self._audio_check.check(
                stamp, msg.sample_rate, msg.channels, msg.first_sample_index, msg.data, arrival
            )
        except BadAudio as error:
            self.get_logger().warning(f"dropping an AudioChunk: {error}", throttle_duration_sec=2.0)
            with self._lock:
                self._counts["audio_chunks_refused"] += 1
            return
        samples = np.array(chunk.frames[:, 0], dtype=np.float32)  # the first channel, its own memory
        with self._lock:
            self._audio_arrival = arrival
            self._counts["audio_chunks"] += 1
            self._counts["audio_frames_missing"] += chunk.gap
            self._counts["audio_restarts"] += chunk.restarted
            if chunk.gap:
                self.get_logger().warning(
                    f"audio dropout: {chunk.gap} frames ({chunk.gap / msg.sample_rate * 1e3:.1f} ms) missing before "
                    f"first_sample_index {msg.first_sample_index}"
                    + (" (heard as silence)" if self._runs and not self._calibrating else ""),
                    throttle_duration_sec=2.0,
                )
                for run in self._runs:
                    run.frames_missing += chunk.gap
            if chunk.restarted:
                self.get_logger().warning(
                    f"audio capture restarted ({chunk.reason})"
                    + ("; the executions being listened to are ignored" if self._runs else ""),
                    throttle_duration_sec=2.0,
                )
                self._runs.clear()
                self._audio.clear()
            self._audio.append(msg.first_sample_index, stamp, samples, chunk.gap)
            for run in list(self._runs):
                # the gap was counted above for every run
                self._deliver(run, msg.first_sample_index, stamp, msg.sample_rate, samples, chunk.gap, count_gap=False)

    def _deliver(
        self, run: Execution, first_index: int, stamp: int, fs: int, samples: np.ndarray, gap: int, count_gap=True
    ) -> None:
        """Called with the lock held: a chunk to an execution, which ends at the first chunk past its motion."""
        if stamp > run.start_ns + int((run.trajectory.duration + MOTION_TAIL_S) * 1e9):
            self._finish(run)
            return
        if count_gap:
            run.frames_missing += gap
        self._listen(run, first_index, stamp, fs, samples)

    def _listen(self, run: Execution, first_index: int, stamp: int, fs: int, samples: np.ndarray) -> None:
        """Called with the lock held: one chunk of an execution's audio."""
        motion_index = first_index + int(round((run.start_ns - stamp) * 1e-9 * fs))
        rehearsal = run.in_rehearsal_window(stamp, len(samples), fs)
        first_chunk, run.heard_from_start = not run.heard_from_start, True
        if self._calibrating:
            run.sample_rate = fs
            if run.motion_audio_index is None:
                run.motion_audio_index = motion_index
            run.motion_audio.append((first_index, samples))
            if rehearsal:
                if run.motion_index is None:
                    run.motion_index = motion_index
                run.audio.append((first_index, samples))
            return
        if run.listener is None:
            reference = self._detectors.get(run.key)
            if reference is not None and rehearsal:
                run.listener = RehearsedListener(reference, motion_index, self.object)
            elif reference is None and run.states is not None and first_chunk:
                run.listener = run.hearing.listener(run.states, run.objects, fs, motion_index)
            else:
                return
        if isinstance(run.listener, RehearsedListener) and not rehearsal:
            return
        heard = run.listener.feed(first_index, samples)
        if heard is not None:
            self._publish(run, heard)

    def _finish(self, run: Execution) -> None:
        """Called with the lock held once an execution's audio is over."""
        if self._calibrating and run.frames_missing:
            self.get_logger().warning(
                f"calibration: an execution of {run.key} had {run.frames_missing} frames of audio missing; "
                "it is not used"
            )
        elif self._calibrating and run.audio:
            audio = align_to_motion(run.audio, run.motion_index)
            self.references.add_execution(
                run.key, CalibrationExecution(audio, run.sample_rate, run.bin_times, run.until)
            )
        if self._calibrating and not run.frames_missing and run.motion_audio:
            first_index = run.motion_audio[0][0]
            audio = np.concatenate([samples for _, samples in run.motion_audio])
            audio_start = (first_index - run.motion_audio_index) / run.sample_rate
            self.motion_executions.add(StoredExecution(run.key, run.trajectory, audio, audio_start, run.sample_rate))
        elif run.listener is not None:
            heard = run.listener.finish()
            if isinstance(run.listener, MotionListener):
                self._counts["motion_executions_heard"] += 1
            if heard is not None:
                self._publish(run, heard)
        self._runs.remove(run)

    def _publish(self, run: Execution, heard: HeardOnset) -> None:
        """Called with the lock held: the onset as a SlipEvent (the tray's motion there from the executed motion)."""
        onset = heard.onset_s
        onset_ns = run.start_ns + int(round(onset * 1e9))
        nearest = min(self._joint_states, key=lambda item: abs(item[0] - onset_ns)) if self._joint_states else None
        q, qd, qdd = (x[0] for x in sample(run.trajectory, [onset]))
        demand_ratios = heard.demand_ratios
        if demand_ratios is None:  # rehearsed: the configured object as it is now, its ratio along the motion
            demand_ratios = object_demand_at(self.robot, q, qd, qdd, [heard.sliding], onset).ratios_by_name
        event = slip_event_msg(
            robot_tray_motion(self.robot, q, qd, qdd),
            nearest[0] if nearest else onset_ns,
            onset_ns,
            nearest[1] if nearest else None,
            heard.sliding,
            heard.score,
            demand_ratios,
        )
        event.confidence, event.background = heard.confidence, heard.background
        self._event_pub.publish(event)
        where = self.robot.tray_pose(q) @ np.append(np.asarray(heard.sliding.centroid, dtype=float), 1.0)
        self._onset_markers.append((event.onset_time, where[:3], heard.sliding.name))
        self._markers_pub.publish(slip_onset_markers(self._onset_markers))
        self._counts["slip_events"] += 1
        self.get_logger().info(
            f"slip heard {onset:.3f} s into the motion ({heard.background}): |v| {event.speed:.3f} m/s, "
            f"alpha {event.alpha:.3f}, {event.object_name}, confidence {event.confidence:.2f}"
        )


def main(args=None):
    run_node(SlipDetectorNode, args, make_executor=events_executor)


if __name__ == "__main__":
    main()
