"""One rosbag2 bag per execution that replays the whole execution: what the cell streamed while it ran.

`CellRecorder(node, client)` receives, raw and with each publisher's QoS, the streams a viewer
or a later analysis needs: the microphone's AudioChunks, /joint_states (through the node's
DriverClient, which receives them once for everyone), /tf, the latched /tf_static and
/robot_description, `markers`, `tray_objects` and `friction_model`, /slip_events and, on the mock,
the simulator's ground truth (mock/object_truth, mock/slip_onsets). Between `start(path)` and
`stop()` every message received goes into the bag at `path`; `write` adds one the owner sends
itself (the trajectory: a FollowJointTrajectory goal is published on no topic).

Latched topics are published once, long before most executions: `start` writes the latest
message of each (per namespace for `markers`, per model name for `friction_model`) at the top
of the bag, so each bag stands alone in `tray-transport view BAG` or Foxglove.

Log times are the wall clock at reception (ns since the Unix epoch), not the ROS time of a
simulated clock, which starts at 1970 in fast mode: the bag is ordered and paced as the cell
ran, and the header stamps inside the messages stay in the cell's clock (joint states and
audio align by them, as live).
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage
from tray_transport_interfaces.msg import AudioChunk, FrictionModel, ObjectTruth, SlipEvent, TrayObjects
from visualization_msgs.msg import MarkerArray

from tray_transport.data.recording import LATCHED_QOS, RELIABLE_QOS, SENSOR_DATA_QOS, BagRecorder
from tray_transport.ros.draining import create_draining_subscription
from tray_transport.ros.driver_client import DriverClient
from tray_transport.ros.markers import MARKERS_TOPIC
from tray_transport.ros.qos import LATCHED, LATCHED_MANY_PUBLISHERS, SLIP_EVENTS_TOPIC
from tray_transport.ros.robot_state_broadcast import TF_QOS

TRAJECTORY_TOPIC = "scaled_joint_trajectory_controller/joint_trajectory"  # the controller's, relative
JOINT_STATES_TOPIC = "joint_states"
RELIABLE = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
FRICTION_MODEL_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=LATCHED.durability)
# Best effort as the microphone publishes, with a deep queue: fast mode sends ~250 chunks/s.
AUDIO_QOS = QoSProfile(depth=500, reliability=qos_profile_sensor_data.reliability)


def ros_type_name(msg_type) -> str:
    """'tf2_msgs/msg/TFMessage' for the class tf2_msgs.msg.TFMessage (the name a bag stores)."""
    return f"{msg_type.__module__.split('.')[0]}/msg/{msg_type.__name__}"


def _markers_key(msg: MarkerArray) -> tuple[str, ...]:
    return tuple(sorted({marker.ns for marker in msg.markers}))


def _model_key(msg: FrictionModel) -> str:
    return msg.name


class CellRecorder:
    """Records the cell's streams received by `node` into one bag at a time (see module doc).

    `client`: the node's DriverClient (keep_history=False), whose joint states are recorded.
    `mock`: also the simulator's truth. Thread-safe: the callbacks run on the node's executor.
    """

    def __init__(self, node: Node, client: DriverClient, audio_topic: str = "audio/contact_mic", mock: bool = True):
        self.node = node
        self.audio_topic = node.resolve_topic_name(audio_topic)
        self.audio_arrived = threading.Event()  # the microphone's stream reaches this node
        self._lock = threading.Lock()
        self._bag: BagRecorder | None = None
        self._types: dict[str, tuple[str, object]] = {}  # resolved topic -> (ROS type name, bag QoS)
        # Latched topics: resolved name -> {key: CDR bytes} of the latest message per key.
        self._latched: dict[str, dict[object, bytes]] = {}
        self._declare(TRAJECTORY_TOPIC, "trajectory_msgs/msg/JointTrajectory", RELIABLE_QOS)
        self._declare(JOINT_STATES_TOPIC, "sensor_msgs/msg/JointState", RELIABLE_QOS)
        client.add_raw_listener(self._streamed(self._resolved(JOINT_STATES_TOPIC)))
        self._declare(audio_topic, ros_type_name(AudioChunk), SENSOR_DATA_QOS)
        self._write_audio = self._streamed(self.audio_topic)
        create_draining_subscription(node, AudioChunk, self.audio_topic, self._on_audio, AUDIO_QOS, raw=True)
        self._stream(TFMessage, "tf", TF_QOS)
        self._stream(SlipEvent, SLIP_EVENTS_TOPIC, RELIABLE)
        self._keep_latest(TFMessage, "tf_static", LATCHED)
        self._keep_latest(String, "robot_description", LATCHED)
        self._keep_latest(TrayObjects, "tray_objects", LATCHED)
        self._keep_latest(FrictionModel, "friction_model", FRICTION_MODEL_QOS, _model_key)
        self._keep_latest(MarkerArray, MARKERS_TOPIC, LATCHED_MANY_PUBLISHERS, _markers_key)
        if mock:
            self._stream(ObjectTruth, "mock/object_truth", RELIABLE)
            self._stream(SlipEvent, "mock/slip_onsets", RELIABLE)

    def _resolved(self, topic: str) -> str:
        return self.node.resolve_topic_name(topic)

    def _declare(self, topic: str, type_name: str, bag_qos) -> None:
        self._types[self._resolved(topic)] = (type_name, bag_qos)

    def _stream(self, msg_type, topic: str, qos: QoSProfile) -> None:
        self._declare(topic, ros_type_name(msg_type), RELIABLE_QOS)
        self.node.create_subscription(msg_type, topic, self._streamed(self._resolved(topic)), qos, raw=True)

    def _keep_latest(self, msg_type, topic: str, qos: QoSProfile, key=None) -> None:
        resolved = self._resolved(topic)
        self._declare(topic, ros_type_name(msg_type), LATCHED_QOS)
        self._latched[resolved] = {}

        def keep(cdr: bytes) -> None:
            which = None if key is None else key(deserialize_message(cdr, msg_type))
            with self._lock:
                self._latched[resolved][which] = cdr
                if self._bag is not None:
                    self._bag.write(resolved, time.time_ns(), cdr)

        self.node.create_subscription(msg_type, topic, keep, qos, raw=True)

    def _streamed(self, resolved: str):
        def write(cdr: bytes) -> None:
            with self._lock:
                if self._bag is not None:
                    self._bag.write(resolved, time.time_ns(), cdr)

        return write

    def _on_audio(self, cdr: bytes) -> None:
        self.audio_arrived.set()
        self._write_audio(cdr)

    def start(self, path: Path) -> None:
        """Open the bag at `path` (complete under that name once stopped) with the latched topics' latest."""
        bag = BagRecorder(Path(path))
        for topic, (type_name, bag_qos) in self._types.items():
            bag.add_topic(topic, type_name, bag_qos)
        with self._lock:
            if self._bag is not None:
                bag.close()
                raise RuntimeError(f"already recording to {self._bag.path}")
            now = time.time_ns()
            for topic, latest in self._latched.items():
                for cdr in latest.values():
                    bag.write(topic, now, cdr)
            self._bag = bag

    def write(self, topic: str, msg) -> None:
        """Add `msg`, sent by the owner on `topic` (relative or absolute, declared here), to the bag if one is open."""
        resolved = self._resolved(topic)
        with self._lock:
            if self._bag is not None:
                self._bag.write(resolved, time.time_ns(), serialize_message(msg))

    def stop(self) -> Path | None:
        """Close the bag being recorded (fsynced, under its final name); returns its path, None if none was open."""
        with self._lock:
            bag, self._bag = self._bag, None
        if bag is None:
            return None
        bag.close()
        return bag.path
