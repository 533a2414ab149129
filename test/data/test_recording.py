"""rosbag2 (mcap) recording: round trip of rclpy-serialized messages, type hashes, crash safety."""

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from rclpy.serialization import serialize_message
from rosbags.interfaces import QosReliability
from rosbags.rosbag2 import Reader
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from tray_transport_interfaces.msg import AudioChunk

from tray_transport.data.recording import (
    SENSOR_DATA_QOS,
    BagRecorder,
    SegmentedRecorder,
    msg_defs_dir,
    project_typestore,
    read_bag,
)

AUDIO = "tray_transport_interfaces/msg/AudioChunk"


def audio_chunk(index: int, frames: int = 1024) -> AudioChunk:
    msg = AudioChunk(sample_rate=44100, channels=1, first_sample_index=index * frames)
    msg.header.stamp.sec, msg.header.frame_id = 1000 + index, "tray"
    msg.data = np.sin(np.arange(frames) * 0.01 * (index + 1)).astype(np.float32).tolist()
    return msg


def test_bag_round_trip_of_rclpy_messages(tmp_path):
    chunks = [audio_chunk(i) for i in range(5)]
    state = JointState(name=["shoulder_pan_joint", "elbow_joint"], position=[0.5, -1.25], velocity=[0.1, 0.0])
    state.header.stamp.sec = 7
    trajectory = JointTrajectory(joint_names=["a", "b"], points=[JointTrajectoryPoint(positions=[1.0, 2.0])])
    trajectory.points[0].time_from_start.nanosec = 2_000_000
    path = tmp_path / "bag"
    with BagRecorder(path) as bag:
        bag.add_topic("/audio/contact_mic", AUDIO, SENSOR_DATA_QOS)
        bag.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        bag.add_topic("/trajectory", "trajectory_msgs/msg/JointTrajectory")
        for i, chunk in enumerate(chunks):
            bag.write("/audio/contact_mic", 10 + i, serialize_message(chunk))
        bag.write("/joint_states", 20, serialize_message(state))
        bag.write("/trajectory", 30, serialize_message(trajectory))
        assert not path.exists(), "an open bag must not be visible under its final name"

    read = list(read_bag(path))
    audio = [(stamp, m) for topic, stamp, m in read if topic == "/audio/contact_mic"]
    assert [stamp for stamp, _ in audio] == [10, 11, 12, 13, 14]
    for (_, got), sent in zip(audio, chunks):
        assert got.first_sample_index == sent.first_sample_index and got.header.frame_id == "tray"
        assert got.header.stamp.sec == sent.header.stamp.sec
        np.testing.assert_array_equal(got.data, np.asarray(sent.data, dtype=np.float32))
    ((_, _, got_state),) = [r for r in read if r[0] == "/joint_states"]
    assert list(got_state.name) == list(state.name) and list(got_state.position) == [0.5, -1.25]
    assert list(got_state.effort) == []
    ((_, _, got_trajectory),) = [r for r in read if r[0] == "/trajectory"]
    assert list(got_trajectory.points[0].positions) == [1.0, 2.0]
    assert got_trajectory.points[0].time_from_start.nanosec == 2_000_000

    metadata = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert metadata["storage_identifier"] == "mcap" and metadata["relative_file_paths"] == ["bag.mcap"]
    with Reader(path) as reader:
        by_topic = {c.topic: c for c in reader.connections}
        assert by_topic["/audio/contact_mic"].msgtype == AUDIO
        assert by_topic["/audio/contact_mic"].ext.offered_qos_profiles[0].reliability == QosReliability.BEST_EFFORT
        assert by_topic["/joint_states"].ext.offered_qos_profiles[0].reliability == QosReliability.RELIABLE


def test_project_types_hash_as_rosidl_hashes_them():
    """The bag's type hashes (RIHS01, from msg_defs) equal those rosidl generated for the built interfaces."""
    store = project_typestore()
    share = Path(sys.prefix) / "share" / "tray_transport_interfaces" / "msg"
    for msg_file in msg_defs_dir().glob("*.msg"):
        generated = json.loads((share / f"{msg_file.stem}.json").read_text())
        expected = {h["type_name"]: h["hash_string"] for h in generated["type_hashes"]}
        name = f"tray_transport_interfaces/msg/{msg_file.stem}"
        assert store.hash_rihs01(name) == expected[name]


def test_bad_use_is_refused(tmp_path):
    with BagRecorder(tmp_path / "bag") as bag:
        with pytest.raises(KeyError, match="unknown message type"):
            bag.add_topic("/x", "tray_transport_interfaces/msg/NoSuchType")
        bag.add_topic("/x", AUDIO)
        with pytest.raises(ValueError, match="added twice"):
            bag.add_topic("/x", AUDIO)
        with pytest.raises(KeyError):
            bag.write("/y", 0, serialize_message(audio_chunk(0)))
    with pytest.raises(FileExistsError):
        BagRecorder(tmp_path / "bag")


def test_segments_split_by_message_time_and_on_request(tmp_path):
    folder = tmp_path / "recording"
    with SegmentedRecorder(folder, segment_s=1.0) as recorder:
        recorder.add_topic("/audio/contact_mic", AUDIO)
        for i in range(25):  # 0.1 s apart: segments [0, 1), [1, 2), [2, 2.45]
            recorder.write("/audio/contact_mic", i * 100_000_000, serialize_message(audio_chunk(i)))
        recorder.split()  # e.g. the end of an execution
        recorder.write("/audio/contact_mic", 2_500_000_000, serialize_message(audio_chunk(25)))
    segments = sorted(p.name for p in folder.iterdir())
    assert segments == ["segment_0000", "segment_0001", "segment_0002", "segment_0003"]
    counts = [sum(1 for _ in read_bag(folder / s)) for s in segments]
    assert counts == [10, 10, 5, 1]
    indices = [m.first_sample_index // 1024 for _, _, m in read_bag(folder)]
    assert indices == list(range(26))


CRASHING_RECORDER = """
import sys, time
from pathlib import Path
from rclpy.serialization import serialize_message
from test_recording import AUDIO, audio_chunk
from tray_transport.data.recording import BagRecorder, SegmentedRecorder
single = BagRecorder(Path(sys.argv[1]) / "single")
single.add_topic("/audio/contact_mic", AUDIO)
recorder = SegmentedRecorder(Path(sys.argv[1]) / "segmented", segment_s=1.0)
recorder.add_topic("/audio/contact_mic", AUDIO)
for i in range(35):
    cdr = serialize_message(audio_chunk(i))
    single.write("/audio/contact_mic", i * 100_000_000, cdr)
    recorder.write("/audio/contact_mic", i * 100_000_000, cdr)
print("wrote 35", flush=True)
time.sleep(60)
"""


def test_kill_9_loses_only_the_segment_in_flight(tmp_path):
    process = subprocess.Popen(
        [sys.executable, "-c", CRASHING_RECORDER, str(tmp_path)],
        stdout=subprocess.PIPE,
        text=True,
        cwd=Path(__file__).parent,
    )
    try:
        assert process.stdout.readline().strip() == "wrote 35"
    finally:
        process.send_signal(signal.SIGKILL)
        process.wait()
    time.sleep(0.1)
    # Segments 0-2 (stamps 0-2.9 s) were closed when later messages arrived; segment 3 was in flight.
    recovered = [m.first_sample_index // 1024 for _, _, m in read_bag(tmp_path / "segmented")]
    assert recovered == list(range(30))
    assert (tmp_path / "segmented" / "segment_0003.partial").is_dir()
    # The unsegmented bag had not been closed: nothing under its name, its partial folder unreadable.
    with pytest.raises(FileNotFoundError):
        list(read_bag(tmp_path / "single"))
    assert (tmp_path / "single.partial").is_dir()
