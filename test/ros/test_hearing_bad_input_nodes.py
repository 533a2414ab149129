"""Issue #14 over DDS: what an attacker (or a broken peer) publishes to slip_detector_node and
mic_capture_node leaves them running, is refused or ignored and counted, and good input
afterwards still works. One process of each for the module.
"""

import array
import threading
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool
from trajectory_msgs.msg import JointTrajectory
from tray_transport_interfaces.msg import AudioChunk

from helpers.ros import NodeProcess, Topic, last_counters
from ros.test_mock_workcell_node import call
from ros.test_slip_detector_inputs import DEGENERATE, good_move
from tray_transport.hearing.sources import frames_to_ns
from tray_transport.model.description import PAPER_START_POSITIONS, UR_JOINT_NAMES
from tray_transport.ros.conversions import nanoseconds_to_time, time_to_nanoseconds

FS = 44100
MIC = "mic_hear"
RELIABLE = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
TRAJECTORY_TOPIC = "/scaled_joint_trajectory_controller/joint_trajectory"


@pytest.fixture(scope="module")
def nodes(tmp_path_factory):
    data = tmp_path_factory.mktemp("hearing")
    root = data / "recordings"
    (root / "session").mkdir(parents=True)
    (data / "elsewhere").mkdir()
    (root / "out").symlink_to(data / "elsewhere")
    detector = NodeProcess.module(
        "tray_transport.ros.slip_detector_node",
        "--ros-args",
        "-p",
        "audio_topic:=/hear/mic",
        "-p",
        f"data_dir:={data / 'noise'}",
        "-p",
        "report_period:=0.3",
    )
    mic = NodeProcess.module(
        "tray_transport.ros.mic_capture_node",
        "--ros-args",
        "-r",
        f"__node:={MIC}",
        "-r",
        f"/audio/contact_mic:=/{MIC}/audio",
        "-p",
        "reliable:=true",
        "-p",
        "report_period:=0.3",
        "-p",
        "source:=sim",
        "-p",
        f"sim_topic:=/{MIC}/fake",
        "-p",
        f"record_dir:={root}",
    )
    detector.wait_for_line("slip detector up", timeout=60)
    mic.wait_for_line("mic capture up", timeout=60)
    yield {"detector": detector, "mic": mic, "root": root, "elsewhere": data / "elsewhere"}
    assert detector.stop() == 0, "the detector did not exit cleanly"
    assert mic.stop() == 0, "mic_capture did not exit cleanly"


@pytest.fixture(scope="module")
def diagnostics(ros_node, nodes):
    topic = Topic(ros_node, DiagnosticArray, "/diagnostics", 50)
    topic.wait_for(
        lambda: last_counters(topic, "slip_detector") and last_counters(topic, MIC),
        timeout=60,
        about=lambda: "no report of the detector or the microphone",
    )
    yield topic
    topic.close()


def publisher(node, kind, topic, qos=RELIABLE):
    pub = node.create_publisher(kind, topic, qos)
    deadline = time.monotonic() + 30
    while pub.get_subscription_count() == 0:
        assert time.monotonic() < deadline, f"nobody subscribes to {topic}"
        time.sleep(0.02)
    time.sleep(0.5)  # best effort readers: matched both ways before anything is sent
    return pub


class Stamps:
    """Increasing stamps (ns) across the module's tests: the nodes check the streams' order."""

    def __init__(self):
        self.ns = 10**12

    def next(self, step_ns=10**7) -> int:
        self.ns += step_ns
        return self.ns


STAMPS = Stamps()


def chunk(index, data, rate=FS, channels=1, stamp_ns=None):
    msg = AudioChunk(
        sample_rate=rate,
        channels=channels,
        first_sample_index=index,
        data=array.array("f", np.asarray(data, dtype=np.float32).tobytes()),
    )
    msg.header.stamp = nanoseconds_to_time(STAMPS.next() if stamp_ns is None else stamp_ns)
    return msg


def wait_for_counts(diagnostics, name, expected: dict, timeout=60):
    def counted():
        counters = last_counters(diagnostics, name)
        return all(int(float(counters.get(k, -1))) == v for k, v in expected.items())

    diagnostics.wait_for(
        counted, timeout=timeout, about=lambda: f"expected {expected}, reported {last_counters(diagnostics, name)}"
    )


def deltas(before: dict, added: dict) -> dict:
    return {key: int(before[key]) + n for key, n in added.items()}


# slip_detector_node --------------------------------------------------------------------------------
@pytest.fixture
def fresh_joint_states(ros_node, nodes):
    """/joint_states at 50 Hz while the test runs: the detector takes trajectories only with a fresh one."""
    states = publisher(ros_node, JointState, "/joint_states")
    stop = threading.Event()

    def run():
        stamp = 10**12
        while not stop.is_set():
            stamp += 20 * 10**6
            msg = JointState(name=list(UR_JOINT_NAMES), position=list(PAPER_START_POSITIONS))
            msg.header.stamp = nanoseconds_to_time(stamp)
            states.publish(msg)
            time.sleep(0.02)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    yield
    stop.set()
    thread.join()
    ros_node.destroy_publisher(states)


def test_any_trajectory_leaves_the_detector_listening(ros_node, nodes, diagnostics, fresh_joint_states):
    """The issue's single point at t = 0 and its class: each ignored (and counted), the node alive,
    and the good trajectories after them listened to."""
    detector = nodes["detector"]
    trajectories = publisher(ros_node, JointTrajectory, TRAJECTORY_TOPIC)
    diagnostics.wait_for(lambda: int(last_counters(diagnostics, "slip_detector")["joint_states"]) > 0, timeout=30)
    before = last_counters(diagnostics, "slip_detector")
    seen = len(detector.lines)
    for msg in DEGENERATE.values():  # the single point at t = 0 first
        trajectories.publish(msg)
        time.sleep(0.02)
    line = detector.wait_for_line("ignoring a trajectory: the motion lasts", after=seen, timeout=30)
    assert "0 ms, less than one 2 ms bin: nothing to hear" in line
    trajectories.publish(good_move())
    trajectories.publish(good_move(velocities=False))
    wait_for_counts(
        diagnostics, "slip_detector", deltas(before, {"trajectories_ignored": len(DEGENERATE), "trajectories": 2})
    )
    assert detector.alive
    # One warning per reason and 2 s at most: 19 bad trajectories in 0.4 s are not 19 lines.
    assert sum("ignoring a trajectory" in line for line in detector.lines[seen:]) < len(DEGENERATE)


def test_a_forged_first_sample_index_is_refused_or_a_restart_not_missing_frames(ros_node, nodes, diagnostics):
    detector = nodes["detector"]
    pub = publisher(ros_node, AudioChunk, "/hear/mic", qos_profile_sensor_data)
    ok = np.zeros(1024)
    start = last_counters(diagnostics, "slip_detector")
    pub.publish(chunk(5000, ok))  # perhaps a restart after the other tests' audio: counted before
    wait_for_counts(diagnostics, "slip_detector", deltas(start, {"audio_chunks": 1}))
    before = last_counters(diagnostics, "slip_detector")
    seen = len(detector.lines)
    for msg in (
        chunk(2**64 - 1, ok),  # the index: 1.8e19 frames "missing"
        chunk(6024 + 10**15, ok),  # a jump of 10^15 frames: 720 years at 44.1 kHz
        chunk(6024 + 10**15 + 1024, ok),  # contiguous with it
        chunk(3000, ok),
    ):  # back: a restart
        time.sleep(0.02)
        pub.publish(msg)
    wait_for_counts(
        diagnostics,
        "slip_detector",
        deltas(before, {"audio_chunks": 3, "audio_chunks_refused": 1, "audio_restarts": 2, "audio_frames_missing": 0}),
    )
    assert "frames ahead" in detector.wait_for_line("audio capture restarted", after=seen)
    pub.publish(chunk(3000 + 1024 + 100, ok))  # an ordinary dropout is still told in frames
    wait_for_counts(diagnostics, "slip_detector", deltas(before, {"audio_chunks": 4, "audio_frames_missing": 100}))
    assert detector.alive


def resident_mib(process: NodeProcess) -> float:
    """The process's resident memory (VmRSS), MiB."""
    with open(f"/proc/{process.process.pid}/status") as status:
        return next(int(line.split()[1]) / 1024 for line in status if line.startswith("VmRSS:"))


def test_huge_audio_chunks_keep_at_most_recent_audio_s(ros_node, nodes, diagnostics):
    """The issue's 450 chunks of 10^5 samples (2.27 s each): the detector keeps 9 s of them, not its
    last 400 chunks (320 MB as float64; measured: +308 MiB of resident memory before, +4 MiB now)."""
    detector = nodes["detector"]
    pub = publisher(ros_node, AudioChunk, "/hear/mic", qos_profile_sensor_data)
    noise = np.random.default_rng(14).uniform(-1, 1, 10**5)
    before = last_counters(diagnostics, "slip_detector")
    resident = resident_mib(detector)
    index = 10**7
    for _ in range(450):  # 17 minutes of audio
        pub.publish(chunk(index, noise, stamp_ns=STAMPS.next(frames_to_ns(10**5, FS))))
        index += 10**5
        time.sleep(0.01)
    pub.publish(chunk(index, np.zeros(1024), stamp_ns=STAMPS.next(frames_to_ns(10**5, FS))))  # an ordinary one after

    def taken() -> int:
        return int(last_counters(diagnostics, "slip_detector")["audio_chunks"]) - int(before["audio_chunks"])

    diagnostics.wait_for(
        lambda: taken() >= 300, timeout=60, about=lambda: str(last_counters(diagnostics, "slip_detector"))
    )
    time.sleep(2.0)  # the last reports: all that arrived is taken
    after = last_counters(diagnostics, "slip_detector")
    grown = resident_mib(detector) - resident
    restarts = int(after["audio_restarts"]) - int(before["audio_restarts"])
    print(
        f"huge chunks: {taken()} of 451 taken, {restarts} restarts, {after.get('audio_kept_s')} s kept, "
        f"resident memory {grown:+.0f} MiB"
    )
    assert grown < 150, f"the detector grew by {grown:.0f} MiB"  # the chunks taken weigh 170 MB as float32
    assert float(after["audio_kept_s"]) <= 9.0
    if restarts <= 1:  # the first may restart after the other tests' audio; more: 27 chunks lost in a row
        assert float(after["audio_kept_s"]) == pytest.approx(9.0, abs=1e-3)
    assert detector.alive


def test_one_chunk_stamped_in_the_future_stops_the_audio_for_2_s_not_for_good(ros_node, nodes, diagnostics):
    """A forged stamp a year ahead: the chunks after it are out of order, until 2 s without accepted
    audio make the next one a restarted capture (before, the stream stayed refused)."""
    detector = nodes["detector"]
    pub = publisher(ros_node, AudioChunk, "/hear/mic", qos_profile_sensor_data)
    index, ok = 10**10, np.zeros(1024)
    pub.publish(chunk(index, ok))
    start = last_counters(diagnostics, "slip_detector")
    wait_for_counts(diagnostics, "slip_detector", {"audio_chunks": int(start["audio_chunks"]) + 1})
    before = last_counters(diagnostics, "slip_detector")
    pub.publish(chunk(index + 1024, ok, stamp_ns=STAMPS.ns + 365 * 86400 * 10**9))
    forged_at = time.monotonic()  # before the detector takes it
    wait_for_counts(diagnostics, "slip_detector", deltas(before, {"audio_chunks": 1}))
    seen, sent, deadline = len(detector.lines), 0, time.monotonic() + 60
    while int(last_counters(diagnostics, "slip_detector")["audio_restarts"]) == int(before["audio_restarts"]):
        assert time.monotonic() < deadline, f"the audio stays refused: {last_counters(diagnostics, 'slip_detector')}"
        index += 1024
        pub.publish(chunk(index + 1024, ok))
        sent += 1
        time.sleep(0.1)
    stopped_for = time.monotonic() - forged_at  # at least the time until the restart
    assert "stamps went back after" in detector.wait_for_line("audio capture restarted", after=seen)
    after = last_counters(diagnostics, "slip_detector")
    refused = int(after["audio_chunks_refused"]) - int(before["audio_chunks_refused"])
    print(f"future stamp: {refused} of {sent} chunks refused, then a restart, {stopped_for:.2f} s after the forged one")
    assert refused >= 1 and stopped_for >= 2.0
    index += 1024
    pub.publish(chunk(index + 1024, ok))  # contiguous: heard
    wait_for_counts(diagnostics, "slip_detector", deltas(after, {"audio_chunks": 1, "audio_frames_missing": 0}))
    assert detector.alive


# mic_capture_node ----------------------------------------------------------------------------------
def test_malformed_sim_chunks_are_dropped_and_counted_and_the_stream_goes_on(ros_node, nodes, diagnostics):
    mic = nodes["mic"]
    fake = publisher(ros_node, AudioChunk, f"/{MIC}/fake")
    audio = Topic(ros_node, AudioChunk, f"/{MIC}/audio", RELIABLE)
    try:
        deadline = time.monotonic() + 30
        while not ros_node.count_publishers(f"/{MIC}/audio"):
            assert time.monotonic() < deadline
            time.sleep(0.05)
        time.sleep(0.5)
        before = last_counters(diagnostics, MIC)
        rng = np.random.default_rng(3)
        good = lambda index: chunk(index, rng.uniform(-1, 1, 1024))  # noqa: E731
        first = good(0)
        fake.publish(first)
        bad = [
            chunk(1024, np.zeros(1500), rate=0),  # ZeroDivisionError in the old Rechunker
            chunk(1024, np.zeros(1500), channels=65535),  # reshape ValueError
            chunk(1024, np.zeros(1501), channels=2),  # a partial frame: reshape ValueError
            chunk(1024, np.full(1024, np.nan)),
            chunk(1024, np.full(1024, np.inf)),
            chunk(1024, np.zeros(1024), stamp_ns=time_to_nanoseconds(first.header.stamp) - 1),  # out of order
            chunk(512, np.zeros(1024)),  # repeats frames already sent on
        ]
        seen = len(mic.lines)
        for msg in bad:
            fake.publish(msg)
            time.sleep(0.02)
        assert "sample_rate 0 Hz; expected 44100" in mic.wait_for_line("dropping a chunk", after=seen)
        sent = [good(1024), good(2048), good(10**15), good(10**15 + 1024)]  # a jump of 10^15 frames: a restart
        for msg in sent:
            fake.publish(msg)
            time.sleep(0.02)
        wait_for_counts(
            diagnostics,
            MIC,
            deltas(before, {"refused_chunks": len(bad), "restarts": 1, "dropped_frames": 0, "chunks": 5}),
        )
        audio.wait_for(lambda: len(audio.messages) >= 5)
    finally:
        audio.close()
        ros_node.destroy_publisher(fake)
    assert mic.alive
    published = audio.messages
    assert [c.first_sample_index for c in published] == [0, 1024, 2048, 10**15, 10**15 + 1024]
    assert all(c.sample_rate == FS and c.channels == 1 and len(c.data) == 1024 for c in published)
    assert all(np.all(np.isfinite(np.asarray(c.data))) for c in published)


def set_record_dir(node, value: str):
    request = SetParameters.Request(
        parameters=[
            Parameter(name="record_dir", value=ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value))
        ]
    )
    (result,) = call(node, SetParameters, f"/{MIC}/set_parameters", request).results
    return result


def record_dir(node) -> str:
    (value,) = call(node, GetParameters, f"/{MIC}/get_parameters", GetParameters.Request(names=["record_dir"])).values
    return value.string_value


def record(node, on: bool):
    return call(node, SetBool, f"/{MIC}/record", SetBool.Request(data=on))


@pytest.mark.parametrize("value", ["/", "../../x", "~root/x", "out", "out/deeper", "session/../../elsewhere", "/tmp"])
def test_a_record_dir_outside_the_root_is_refused(ros_node, nodes, value):
    result = set_record_dir(ros_node, value)
    assert not result.successful and "outside the recordings root" in result.reason, result.reason
    assert record_dir(ros_node) == str(nodes["root"])  # unchanged
    started = record(ros_node, True)
    assert started.success and started.message.startswith(str(nodes["root"] / "contact_mic_")), started.message
    assert record(ros_node, False).success
    assert not any(nodes["elsewhere"].iterdir())
    assert nodes["mic"].alive


def test_a_record_dir_under_the_root_is_taken_and_checked_again_when_recording(ros_node, nodes):
    root = nodes["root"]
    assert set_record_dir(ros_node, "session").successful
    started = record(ros_node, True)
    assert started.success and started.message.startswith(str(root / "session" / "contact_mic_")), started.message
    assert record(ros_node, False).success
    # A folder that was under the root when set, and became a link out of it before recording.
    (root / "later").mkdir()
    assert set_record_dir(ros_node, str(root / "later")).successful
    (root / "later").rmdir()
    (root / "later").symlink_to(nodes["elsewhere"])
    refused = record(ros_node, True)
    assert not refused.success and "outside the recordings root" in refused.message, refused.message
    assert not any(nodes["elsewhere"].iterdir())
    assert set_record_dir(ros_node, str(root)).successful
    assert nodes["mic"].alive


@pytest.mark.parametrize("value", ["0.5", "61.0", "5"])
def test_a_recent_audio_s_out_of_range_stops_the_detector_with_the_reason(value):
    process = NodeProcess.module(
        "tray_transport.ros.slip_detector_node", "--ros-args", "-p", f"recent_audio_s:={value}"
    )
    process.wait_for_line(r"bad parameters: recent_audio_s must be a float in \[1, 60\]", timeout=60)
    process.process.wait(timeout=20)
    assert process.process.returncode == 2
