"""rosbag2 (mcap) recording on `rosbags`, for the microphone and the data collection.

`BagRecorder(path)` writes one rosbag2 bag with mcap storage: topics added with their ROS type
name ("tray_transport_interfaces/msg/AudioChunk", "sensor_msgs/msg/JointState", ...), messages
written as the CDR bytes that `rclpy.serialization.serialize_message` produces. The project's
own types are registered from msg_defs/tray_transport_interfaces/msg/*.msg into a ROS 2 Jazzy typestore, so the bag
carries their definitions and hashes and plays back with `ros2 bag play`.

What survives a crash: rosbags buffers each mcap chunk (up to 1 MiB) in memory and writes the
index, the footer and metadata.yaml only when the bag is closed, so a bag whose writer is
killed is unreadable. A bag is therefore written inside `<path>.partial/` and moved to
`<path>` once closed and fsynced: a bag under its own name is always complete. To bound what a crash
loses, `SegmentedRecorder(folder, segment_s)` records a sequence of such bags
(`folder/segment_0000`, ...), closing one and opening the next every `segment_s` of message
time or on `split()` (e.g. at the end of each execution): a kill -9 loses at most the segment
in flight, which stays behind as `segment_NNNN.partial`. `read_bag` reads a bag or all the
closed segments of a folder in order. `folder_under` keeps a folder chosen at run time
inside a configured root.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Self

from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from tray_transport.resources import PACKAGE_ROOT

INTERFACES_PACKAGE = "tray_transport_interfaces"
PARTIAL_SUFFIX = ".partial"
SEGMENT_PREFIX = "segment_"


def _qos(reliability: QosReliability, depth: int, durability: QosDurability = QosDurability.VOLATILE) -> Qos:
    never = QosTime(sec=0, nsec=0)
    return Qos(
        QosHistory.KEEP_LAST,
        depth,
        reliability,
        durability,
        never,
        never,
        QosLiveliness.AUTOMATIC,
        never,
        False,
    )


# The publishers' offered QoS, stored per topic so that a playback offers the same.
RELIABLE_QOS = _qos(QosReliability.RELIABLE, 10)
SENSOR_DATA_QOS = _qos(QosReliability.BEST_EFFORT, 5)  # rclpy's qos_profile_sensor_data
LATCHED_QOS = _qos(QosReliability.RELIABLE, 1, QosDurability.TRANSIENT_LOCAL)  # a playback latches them again


def msg_defs_dir() -> Path:
    """The .msg files of tray_transport_interfaces: in the source tree's msg_defs/, else the installed share."""
    source = PACKAGE_ROOT.parent / "msg_defs" / "tray_transport_interfaces" / "msg"
    if (source / "AudioChunk.msg").exists():
        return source
    from ament_index_python.packages import get_package_share_directory

    return Path(get_package_share_directory(INTERFACES_PACKAGE)) / "msg"


def project_typestore() -> Typestore:
    """A ROS 2 Jazzy typestore with the project's own message types registered."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for path in sorted(msg_defs_dir().glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(encoding="utf-8"), f"{INTERFACES_PACKAGE}/msg/{path.stem}"))
    store.register(types)
    return store


def folder_under(root: Path, folder: str | Path) -> Path:
    """`folder` resolved, if it is `root` or a folder under it; ValueError with the reason otherwise.

    `~` and `~user` are expanded; a relative `folder` is taken from `root`; `..` and symbolic
    links are resolved (those that exist now) before the comparison, so that neither leads
    out of `root` (itself resolved the same way).
    """
    root = Path(root).expanduser().resolve()
    resolved = (root / Path(folder).expanduser()).resolve()
    if not resolved.is_relative_to(root):
        raise ValueError(f"{str(folder)!r} resolves to {resolved}, outside the recordings root {root}")
    return resolved


class BagRecorder:
    """One rosbag2 bag with mcap storage, complete under `path` only once closed.

    Messages go to `<path>.partial/<name>` until `close()` (or the end of a `with` block),
    which writes the index and metadata, fsyncs and moves the bag folder to `path`.
    """

    def __init__(self, path: Path, typestore: Typestore | None = None):
        self.path = Path(path)
        if self.path.exists():
            raise FileExistsError(f"{self.path} exists already")
        self.typestore = typestore or project_typestore()
        self._partial_dir = self.path.with_name(self.path.name + PARTIAL_SUFFIX)
        self._partial_dir.mkdir()
        self._partial = self._partial_dir / self.path.name  # the mcap file is named after its folder
        self._writer = Writer(self._partial, version=Writer.VERSION_LATEST, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._connections = {}
        self.message_count = 0

    def add_topic(self, topic: str, msgtype: str, qos: Qos = RELIABLE_QOS) -> None:
        """Declare a topic and its type, e.g. ("/joint_states", "sensor_msgs/msg/JointState")."""
        if topic in self._connections:
            raise ValueError(f"topic {topic} added twice")
        if msgtype not in self.typestore.fielddefs:
            raise KeyError(f"unknown message type {msgtype!r}")
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, typestore=self.typestore, offered_qos_profiles=[qos]
        )

    def write(self, topic: str, stamp_ns: int, cdr: bytes) -> None:
        """Append one serialized (CDR) message, stamped `stamp_ns` (ns since the epoch of the ROS clock).

        rclpy's serialize_message (rmw_fastrtps, Jazzy) returns the estimated size: uninitialised
        alignment padding and up to a dozen bytes of tail, which rosbags' reader rejects. The
        message is therefore decoded as its topic's type (which also checks it is one) and
        stored re-encoded, zero-padded and exactly sized.
        """
        connection = self._connections[topic]
        msgdef = self.typestore.get_msgdef(connection.msgtype)
        decode = msgdef.deserialize_cdr_le if cdr[1] else msgdef.deserialize_cdr_be
        message, _ = decode(memoryview(cdr)[4:], 0, msgdef.cls, self.typestore)
        self._writer.write(connection, stamp_ns, self.typestore.serialize_cdr(message, connection.msgtype))
        self.message_count += 1

    def close(self) -> None:
        """Finish the bag and give it its final name (idempotent)."""
        if self._writer is None:
            return
        self._writer.close()
        self._writer = None
        for file in self._partial.iterdir():
            with open(file, "rb") as handle:
                os.fsync(handle.fileno())
        os.rename(self._partial, self.path)
        self._partial_dir.rmdir()
        directory = os.open(self.path.parent, os.O_RDONLY)
        try:
            os.fsync(directory)
        finally:
            os.close(directory)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class SegmentedRecorder:
    """A recording as a folder of closed bags, one per `segment_s` of message time or per `split()`.

    Same `add_topic`/`write` interface as BagRecorder; topics are re-declared in every segment.
    """

    def __init__(self, folder: Path, segment_s: float | None = 10.0, typestore: Typestore | None = None):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=False)
        self.segment_ns = None if segment_s is None else int(segment_s * 1e9)
        self.typestore = typestore or project_typestore()
        self._topics: dict[str, tuple[str, Qos]] = {}
        self._bag: BagRecorder | None = None
        self._segment_start_ns = 0
        self.segments_closed = 0
        self.message_count = 0

    def add_topic(self, topic: str, msgtype: str, qos: Qos = RELIABLE_QOS) -> None:
        if topic in self._topics:
            raise ValueError(f"topic {topic} added twice")
        if msgtype not in self.typestore.fielddefs:
            raise KeyError(f"unknown message type {msgtype!r}")
        self._topics[topic] = (msgtype, qos)
        if self._bag is not None:
            self._bag.add_topic(topic, msgtype, qos)

    def write(self, topic: str, stamp_ns: int, cdr: bytes) -> None:
        if topic not in self._topics:
            raise KeyError(f"topic {topic} was not added")
        if (
            self._bag is not None
            and self.segment_ns is not None
            and stamp_ns >= self._segment_start_ns + self.segment_ns
        ):
            self.split()
        if self._bag is None:
            self._bag = BagRecorder(self.folder / f"{SEGMENT_PREFIX}{self.segments_closed:04d}", self.typestore)
            for name, (msgtype, qos) in self._topics.items():
                self._bag.add_topic(name, msgtype, qos)
            self._segment_start_ns = stamp_ns
        self._bag.write(topic, stamp_ns, cdr)
        self.message_count += 1

    def split(self) -> None:
        """Close the segment being written (the next write opens a new one)."""
        if self._bag is not None:
            self._bag.close()
            self._bag = None
            self.segments_closed += 1

    def close(self) -> None:
        self.split()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def bag_paths(path: Path) -> list[Path]:
    """The closed bags at `path`: the bag itself, or a recording folder's segments in order."""
    path = Path(path)
    if (path / "metadata.yaml").exists():
        return [path]
    segments = sorted(p for p in path.glob(SEGMENT_PREFIX + "*") if p.is_dir() and not p.name.endswith(PARTIAL_SUFFIX))
    if not segments:
        raise FileNotFoundError(f"no closed rosbag2 bag at {path}")
    return segments


def read_bag(path: Path, typestore: Typestore | None = None) -> Iterator[tuple[str, int, object]]:
    """(topic, stamp ns, message) of every message of a bag or recording folder, in stamp order per bag."""
    store = typestore or project_typestore()
    for bag in bag_paths(path):
        with Reader(bag) as reader:
            for connection, stamp_ns, raw in reader.messages():
                yield connection.topic, stamp_ns, store.deserialize_cdr(raw, connection.msgtype)


def read_bag_cdr(path: Path) -> Iterator[tuple[str, str, int, bytes]]:
    """(topic, ROS type name, log time ns, CDR bytes) of every message of a bag or recording folder,
    in log-time order per bag: for a reader that deserializes them itself (rclpy's deserialize_message)."""
    for bag in bag_paths(path):
        with Reader(bag) as reader:
            for connection, stamp_ns, raw in reader.messages():
                yield connection.topic, connection.msgtype, stamp_ns, bytes(raw)
