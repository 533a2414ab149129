"""view_node: the live web view of a cell (tray_transport.view.page), fed from its topics or a bag.

Joins the cell by its relative names (`-r __ns:=/cell1` for a cell in a namespace): tf (the arm's joint
positions read off its links' transforms, view.cell_state.JointsFromTf: the arm, the tray, the "now" of
the executing motion), markers (the objects from the simulator's truth,
the planned tray path, the heard onsets: tray_transport.ros.markers), the microphone's AudioChunk on
`audio_topic` (the spectrogram), slip_events (the onsets on the spectrogram, and a line each),
friction_model (alpha(v) of each version), tray_objects and the trajectories sent to the controller
(its topic and the detector's `slip_detector/executions`): the friction margin along each executed
motion, Coulomb and under the newest friction model. Serves the page on `host`:`port` (127.0.0.1 by
default, as DDS stays on loopback) and logs its URL once up.

Replay: `ViewNode(bag=path)` subscribes to nothing and feeds the same callbacks from a recorded bag
(tray_transport.data.recording) at its log times' pace, on a thread of its own.

What it costs the cell: its subscriptions only (the page's updates leave from this process at
`refresh_rate`, whatever the streams' rates). It spins on rclpy's EventsExecutor and follows the arm
on tf (50 Hz) rather than joint_states (500 Hz, 2,850 in fast mode), as RViz does: taking every
joint state was 40 % of its CPU in fast mode (bench/README). A bag without tf is replayed from its
joint_states.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from pathlib import Path

import numpy as np
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from tf2_msgs.msg import TFMessage
from trajectory_msgs.msg import JointTrajectory
from tray_transport_interfaces.msg import AudioChunk, SlipEvent, TrayObjects
from tray_transport_interfaces.msg import FrictionModel as FrictionModelMsg
from visualization_msgs.msg import Marker, MarkerArray

from tray_transport.data.recording import read_bag_cdr
from tray_transport.model.description import RobotConfig
from tray_transport.model.robot import TrayRobot, pose_matrix
from tray_transport.model.trajectory import TrajectoryRejected
from tray_transport.physics.friction import FrictionModel, SampledFrictionScale
from tray_transport.planning.request import RequestError, check_objects
from tray_transport.resources import DEFAULT_ROBOT_CONFIG
from tray_transport.ros.conversions import time_to_nanoseconds, trajectory_from_msg, transport_object_from_msg
from tray_transport.ros.markers import MARKERS_TOPIC, OBJECTS_NS, SLIP_ONSETS_NS, TRAY_PATH_NS
from tray_transport.ros.parameters import FIXED_AT_START, SettingsParameters, setting
from tray_transport.ros.qos import DETECTOR_EXECUTIONS_TOPIC, LATCHED, LATCHED_MANY_PUBLISHERS, SLIP_EVENTS_TOPIC
from tray_transport.ros.robot_state_broadcast import TF_QOS
from tray_transport.ros.runner import events_executor, run_node
from tray_transport.view.cell_state import JointsFromTf, margin_over_time
from tray_transport.view.page import CellPage

AT_START = FIXED_AT_START


@dataclasses.dataclass
class ViewSettings:
    """view_node's parameters; config/view.yaml overrides them."""

    port: int = setting(8080, "Port of the page", low=1, high=65535, read_only=f"{AT_START} (the server is bound)")
    host: str = setting(
        "127.0.0.1", "Address the page is served on (0.0.0.0: every interface)", read_only=f"{AT_START} (the server)"
    )
    audio_topic: str = setting(
        "audio/contact_mic", "AudioChunk topic of the contact microphone", read_only=f"{AT_START} (subscribed)"
    )
    trajectory_topic: str = setting(
        "scaled_joint_trajectory_controller/joint_trajectory",
        "The controller's trajectory topic",
        read_only=f"{AT_START} (subscribed)",
    )
    refresh_rate: float = setting(
        20.0, "Page updates per second, whatever the streams' rates", unit="Hz", low=1.0, high=60.0, read_only=AT_START
    )
    robot_config: str = setting(
        "", "Robot config YAML; empty: the package's ur5e.yaml", read_only=f"{AT_START} (the robot model is built)"
    )


def _position(marker: Marker) -> tuple[float, float, float]:
    return (marker.pose.position.x, marker.pose.position.y, marker.pose.position.z)


def _rgb(marker: Marker) -> tuple[int, int, int]:
    return tuple(int(round(255 * c)) for c in (marker.color.r, marker.color.g, marker.color.b))


class ViewNode(Node):
    def __init__(self, bag: str | Path | None = None, **node_options):
        super().__init__("view", **node_options)
        self.parameters = SettingsParameters(self, ViewSettings)
        settings = self.parameters.settings
        self.robot = TrayRobot(RobotConfig.load(settings.robot_config or DEFAULT_ROBOT_CONFIG))
        self.page = CellPage(self.robot, port=settings.port, host=settings.host)
        self._lock = threading.Lock()
        self._q: np.ndarray | None = None
        self._state_ns = 0
        self._joints_from_tf = JointsFromTf(self.robot)
        self._arm_links = set(self._joints_from_tf.links)
        self._objects = []  # TransportedObjects of the latest tray_objects
        self._model = FrictionModel.coulomb()
        self._motion_start_ns: int | None = None  # the executing motion's start (its trajectory's stamp)
        self._motion_s = 0.0  # and duration
        self._audio_clock: tuple[int, int, int] | None = None  # the newest chunk's stamp ns, first index, rate
        self.create_timer(1.0 / settings.refresh_rate, self._refresh)
        # Topic -> (message type, callback): what a replay feeds (the subscriptions: _subscribe).
        self._handlers = {
            "tf": (TFMessage, self._on_tf),
            "joint_states": (JointState, self._on_joint_state),  # a bag without tf
            MARKERS_TOPIC: (MarkerArray, self._on_markers),
            settings.audio_topic: (AudioChunk, self._on_audio),
            SLIP_EVENTS_TOPIC: (SlipEvent, self._on_slip_event),
            "friction_model": (FrictionModelMsg, self._on_friction_model),
            "tray_objects": (TrayObjects, self._on_tray_objects),
            settings.trajectory_topic: (JointTrajectory, self._on_trajectory),
            DETECTOR_EXECUTIONS_TOPIC: (JointTrajectory, self._on_trajectory),
        }
        if bag is None:
            self._subscribe(settings)
            source = "the cell's topics"
        else:
            self._replay = threading.Thread(target=self._play, args=(Path(bag),), name="replay", daemon=True)
            self._replay.start()
            source = f"the bag {bag}"
        self.source = source

    def _subscribe(self, settings: ViewSettings) -> None:
        """The live streams, each with its publisher's QoS (the latched ones transient local)."""
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        versions = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=LATCHED.durability)
        audio = QoSProfile(depth=100, reliability=qos_profile_sensor_data.reliability)
        self.create_subscription(TFMessage, "tf", self._on_tf, TF_QOS)
        self.create_subscription(MarkerArray, MARKERS_TOPIC, self._on_markers, LATCHED_MANY_PUBLISHERS)
        self.create_subscription(AudioChunk, settings.audio_topic, self._on_audio, audio)
        self.create_subscription(SlipEvent, SLIP_EVENTS_TOPIC, self._on_slip_event, reliable)
        self.create_subscription(FrictionModelMsg, "friction_model", self._on_friction_model, versions)
        self.create_subscription(TrayObjects, "tray_objects", self._on_tray_objects, LATCHED)
        self.create_subscription(JointTrajectory, settings.trajectory_topic, self._on_trajectory, reliable)
        self.create_subscription(JointTrajectory, DETECTOR_EXECUTIONS_TOPIC, self._on_trajectory, reliable)

    def _play(self, bag: Path) -> None:
        """Feed the bag's messages of the view's topics to their callbacks at the pace of their log times."""
        wall0 = log0 = None
        by_name = {self.resolve_topic_name(topic): handler for topic, handler in self._handlers.items()}
        for topic, _, log_ns, raw in read_bag_cdr(bag):
            if topic not in by_name:
                continue
            msg_type, handler = by_name[topic]
            if wall0 is None:
                wall0, log0 = time.monotonic(), log_ns
            time.sleep(max(0.0, wall0 + (log_ns - log0) * 1e-9 - time.monotonic()))
            handler(deserialize_message(raw, msg_type))
        self.get_logger().info(f"replay of {bag} done")

    # Streams ------------------------------------------------------------------------------------
    def _on_tf(self, msg: TFMessage) -> None:
        rotations, stamp_ns = {}, 0
        for transform in msg.transforms:
            if transform.child_frame_id in self._arm_links:
                r = transform.transform.rotation
                quaternion = np.array([r.x, r.y, r.z, r.w])
                norm = np.linalg.norm(quaternion)
                if not np.isfinite(norm) or norm < 1e-6:
                    return  # not a rotation
                rotations[transform.child_frame_id] = pose_matrix(np.zeros(3), quaternion / norm)[:3, :3]
                stamp_ns = time_to_nanoseconds(transform.header.stamp)
        q = self._joints_from_tf.positions(rotations)
        if q is None:
            return  # not the arm's links (another broadcaster), or not all of them
        self._set_arm(q, stamp_ns)

    def _on_joint_state(self, msg: JointState) -> None:
        names = list(msg.name)
        if len(msg.position) != len(names) or not set(self.robot.joint_names) <= set(names):
            return  # not the arm's joints
        q = np.asarray(msg.position, dtype=float)[[names.index(name) for name in self.robot.joint_names]]
        if np.all(np.isfinite(q)):
            self._set_arm(q, time_to_nanoseconds(msg.header.stamp))

    def _set_arm(self, q: np.ndarray, stamp_ns: int) -> None:
        with self._lock:
            self._q, self._state_ns = q, stamp_ns
        self.page.set_joint_positions(q)

    def _on_markers(self, msg: MarkerArray) -> None:
        by_ns = {}
        for marker in msg.markers:
            if marker.action == Marker.ADD:
                by_ns.setdefault(marker.ns, []).append(marker)
        if OBJECTS_NS in by_ns or any(m.action == Marker.DELETEALL and m.ns == OBJECTS_NS for m in msg.markers):
            objects = [(m.text, _position(m), _rgb(m)) for m in by_ns.get(OBJECTS_NS, [])]
            self.page.set_objects(objects)
        if TRAY_PATH_NS in by_ns:
            self.page.set_tray_path([(p.x, p.y, p.z) for p in by_ns[TRAY_PATH_NS][0].points])
        if SLIP_ONSETS_NS in by_ns:
            self.page.set_onsets([(m.text, _position(m)) for m in by_ns[SLIP_ONSETS_NS]])

    def _on_audio(self, msg: AudioChunk) -> None:
        if msg.channels != 1 or msg.sample_rate == 0:
            return
        self._audio_clock = (time_to_nanoseconds(msg.header.stamp), msg.first_sample_index, msg.sample_rate)
        self.page.add_audio(msg.sample_rate, msg.first_sample_index, msg.data)

    def _on_slip_event(self, msg: SlipEvent) -> None:
        onset_ns = time_to_nanoseconds(msg.onset_time)
        index = None
        if self._audio_clock is not None:
            stamp_ns, first, rate = self._audio_clock
            index = first + int(round((onset_ns - stamp_ns) * 1e-9 * rate))
        into = None if self._motion_start_ns is None else (onset_ns - self._motion_start_ns) * 1e-9
        seconds = f" {into:.3f} s into the motion," if into is not None and 0.0 <= into <= self._motion_s else ""
        self.page.add_heard_onset(
            index,
            f"**{msg.object_name}** slid{seconds} |v| {msg.speed:.2f} m/s, alpha {msg.alpha:.3f}, "
            f"score {msg.score:.1f}, confidence {msg.confidence:.2f} ({msg.background})",
        )

    def _on_friction_model(self, msg: FrictionModelMsg) -> None:
        if len(msg.speeds) < 2:
            return  # a weights-only model has no curve to draw
        try:
            alpha = SampledFrictionScale(msg.speeds, msg.alphas)  # the planner's own checks of a curve
        except ValueError as error:
            self.get_logger().warn(f"friction model {msg.name} v{msg.version} not drawn: {error}")
            return
        self._model = FrictionModel.learned(msg.name, alpha, msg.version)
        self.page.add_friction_model(msg.name, msg.version, alpha.speeds, alpha.alphas)

    def _on_tray_objects(self, msg: TrayObjects) -> None:
        objects = [transport_object_from_msg(o) for o in msg.objects]
        try:
            check_objects(objects, self.robot.tray_radius)
        except RequestError as error:
            self.get_logger().warn(f"tray_objects not drawn: {error}")
            return
        self._objects = objects

    def _on_trajectory(self, msg: JointTrajectory) -> None:
        with self._lock:
            q = self._q
        if q is None or not self._objects:
            return
        try:
            trajectory = trajectory_from_msg(msg).reordered(self.robot.joint_names).with_start_state(q)
        except (TrajectoryRejected, ValueError) as error:
            self.get_logger().warn(f"a trajectory not drawn: {error}", throttle_duration_sec=5.0)
            return
        times, coulomb = margin_over_time(self.robot, trajectory, self._objects, FrictionModel.coulomb())
        _, modelled = margin_over_time(self.robot, trajectory, self._objects, self._model)
        self._motion_start_ns = time_to_nanoseconds(msg.header.stamp) or self._state_ns
        self._motion_s = trajectory.duration
        self.page.set_margin(times, coulomb, modelled, self._model.name)

    def _refresh(self) -> None:
        if self._motion_start_ns is not None:
            self.page.set_margin_now((self._state_ns - self._motion_start_ns) * 1e-9)
        self.page.refresh()

    def destroy_node(self) -> None:
        self.page.close()
        super().destroy_node()


def run_view(
    bag: str | None = None, port: int = 8080, host: str = "127.0.0.1", namespace: str = "", audio_topic: str = ""
) -> int:
    """`tray-transport view`: join the cell on loopback DDS (ROS_DOMAIN_ID from the environment) or
    replay `bag`, print the page's URL as the first line, serve until Ctrl-C or SIGTERM."""
    from rclpy.parameter import Parameter

    from tray_transport.ros.environment import joined_ros_environment

    joined_ros_environment()
    overrides = [Parameter("port", value=port), Parameter("host", value=host)]
    if audio_topic:
        overrides.append(Parameter("audio_topic", value=audio_topic))

    def make_node() -> ViewNode:
        node = ViewNode(bag=bag, namespace=namespace, parameter_overrides=overrides)
        print(node.page.url, flush=True)
        node.get_logger().info(f"view up: {node.page.url} shows {node.source}")
        return node

    run_node(make_node, make_executor=events_executor)
    return 0


def main(args=None):
    def make_node() -> ViewNode:
        node = ViewNode()
        node.get_logger().info(f"view up: {node.page.url} shows {node.source}")
        return node

    run_node(make_node, args, make_executor=events_executor)


if __name__ == "__main__":
    main()
