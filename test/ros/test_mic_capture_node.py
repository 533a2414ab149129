"""mic_capture_node in its own process: file replay, the simulator's stream, a forced gap, recording, a real device."""

import itertools
import time

import numpy as np
import pytest
import soundfile
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_srvs.srv import SetBool
from tray_transport_interfaces.msg import AudioChunk

from hearing.test_audio_sources import LEAD_IN, known_signal, pulse  # noqa: F401 (pulse: the PulseAudio fixture)
from helpers.ros import NodeProcess, Topic, last_counters
from ros.test_mock_workcell_node import call
from tray_transport.data.recording import read_bag
from tray_transport.hearing.sources import frames_to_ns
from tray_transport.ros.conversions import nanoseconds_to_time, time_to_nanoseconds

RATE = 44100
NODE = "tray_transport.ros.mic_capture_node"
RELIABLE = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)


def mic_node(name, *params, reliable=True):
    args = [
        "--ros-args",
        "-r",
        f"__node:={name}",
        "-r",
        f"/audio/contact_mic:=/{name}/audio",
        "-p",
        f"reliable:={str(reliable).lower()}",
        "-p",
        "report_period:=0.3",
        *[a for p in params for a in ("-p", p)],
    ]
    process = NodeProcess.module(NODE, *args)
    process.wait_for_line("mic capture up", timeout=30)
    return process


def samples_of(chunks) -> np.ndarray:
    return np.concatenate([np.asarray(c.data, dtype=np.float32) for c in chunks])


def test_file_replay_at_real_speed_with_exact_samples(ros_node, tmp_path):
    recorded = np.random.default_rng(5).integers(-32768, 32767, int(0.5 * RATE), dtype=np.int16)
    soundfile.write(tmp_path / "mic.wav", recorded, RATE, subtype="PCM_16")
    audio = Topic(ros_node, AudioChunk, "/mic_file/audio", RELIABLE)
    # looped: the replay starts with the node, before the test's subscription has matched
    node = mic_node(
        "mic_file", "source:=file", f"file_path:={tmp_path / 'mic.wav'}", "chunk_frames:=1024", "loop:=true"
    )
    try:
        audio.wait_for(lambda: len(audio.messages) >= 40)  # 0.93 s: through the end of the file and on
    finally:
        node.stop()
        audio.close()
    chunks = audio.messages
    first = chunks[0].first_sample_index
    assert [c.first_sample_index for c in chunks] == [first + 1024 * i for i in range(len(chunks))]
    expected = recorded[np.arange(first, first + 1024 * len(chunks)) % len(recorded)] / 32768.0
    np.testing.assert_array_equal(samples_of(chunks), expected)
    assert {(c.sample_rate, c.channels, c.header.frame_id) for c in chunks} == {(RATE, 1, "tray")}
    stamps = np.array([time_to_nanoseconds(c.header.stamp) for c in chunks])
    start_ns = stamps[0] - frames_to_ns(first, RATE)
    assert np.abs(stamps - start_ns - [frames_to_ns(c.first_sample_index, RATE) for c in chunks]).max() <= 1
    # real speed: each chunk arrives once its last frame's time has passed, and most not much later. The stamps
    # advance exactly at the sample rate (above), so no chunk arriving before its end means the replay never runs
    # ahead of real time. A chunk or a few may come late while discovery settles or the machine stalls (CI measured
    # one 289 ms late first chunk), so the lag is bounded by its median and the faster-than-real-time bound by the
    # minimum, not by the span of all arrivals.
    delay = (np.array(audio.arrivals) - stamps - frames_to_ns(1024, RATE)) * 1e-9
    measured = (
        f"chunk arrival after its end: min {delay.min() * 1e3:.1f} / median {np.median(delay) * 1e3:.1f} / "
        f"max {delay.max() * 1e3:.1f} ms over {len(chunks)} chunks"
    )
    print(f"file replay: {measured}")
    assert delay.min() > -0.002 and np.median(delay) < 0.05, measured


def test_sim_source_republishes_the_simulator_stream_rechunked(ros_node):
    mock = Topic(
        ros_node, AudioChunk, "/mic_sim/mock", QoSProfile(depth=200, reliability=ReliabilityPolicy.BEST_EFFORT)
    )
    audio = Topic(ros_node, AudioChunk, "/mic_sim/audio", RELIABLE)
    diagnostics = Topic(ros_node, DiagnosticArray, "/diagnostics", 10)
    # The node first, the simulator after: the node publishes only what the simulator sends, and
    # the reliable stream must reach the test from the first chunk on, since the node's counters
    # below must equal what the test received. A chunk published before the node's publisher has
    # matched the test's subscription is lost to the test (volatile) but counted by the node:
    # starting the simulator while the node was already streaming made that count never match
    # on the loaded 2-core machine. The simulator's start-up (seconds) and its own matching with
    # the node come after the node has matched the test.
    node = mic_node("mic_sim", "source:=sim", "sim_topic:=/mic_sim/mock", "chunk_frames:=2048")
    driver = None
    try:
        deadline = time.monotonic() + 30
        while not (ros_node.count_publishers("/mic_sim/audio") and ros_node.count_subscribers("/mic_sim/mock")):
            assert time.monotonic() < deadline, "mic_sim's topics not discovered"
            time.sleep(0.05)
        driver = NodeProcess.module(
            "tray_transport.ros.mock_ur5e_driver_node", "--ros-args", "-r", "/mock/contact_mic:=/mic_sim/mock"
        )
        driver.wait_for_line("simulated workcell on", timeout=60)
        # Deadlines: 60 chunks are 2.8 s of audio, a report comes every 0.3 s; 60 s leave room
        # for the start-up and a machine busy with other work without hiding a count that never
        # matches (the wait fails then, showing both counts).
        audio.wait_for(lambda: len(audio.messages) >= 60, timeout=60)
        driver.stop()  # no more audio: the node's last report then counts every chunk the test received
        diagnostics.wait_for(
            lambda: last_counters(diagnostics, "mic_sim").get("chunks") == str(len(audio.messages)),
            timeout=30,
            about=lambda: (
                f"node counters {last_counters(diagnostics, 'mic_sim')}, {len(audio.messages)} chunks received"
            ),
        )
    finally:
        node.stop()
        if driver is not None:
            driver.stop()
        for topic in (mock, audio, diagnostics):
            topic.close()
    chunks = audio.messages
    # Best effort from the simulator can lose a chunk on a loaded machine: the node then ends its chunk
    # early and counts the frames; the gaps seen here must add up to its count.
    gaps = [b.first_sample_index - a.first_sample_index - len(a.data) for a, b in itertools.pairwise(chunks)]
    assert min(gaps) >= 0
    counters = last_counters(diagnostics, "mic_sim")
    assert int(counters["dropped_frames"]) == sum(gaps) <= 0.1 * 2048 * len(chunks)
    assert counters["restarts"] == "0"
    assert all(len(c.data) == 2048 for c, gap in zip(chunks, gaps) if gap == 0)
    by_index = {m.first_sample_index: m for m in mock.messages}  # the simulator's 1024-frame chunks
    # The test's subscription to the simulator matches it at about the time the node's does (the
    # simulator starts last): chunks from before the test's first simulator message cannot be compared.
    comparable = [c for c in chunks if c.first_sample_index >= min(by_index)]
    assert len(comparable) >= 20
    compared = 0
    for chunk in comparable:
        pieces = [by_index.get(chunk.first_sample_index + k) for k in range(0, len(chunk.data), 1024)]
        if None in pieces:
            continue  # a best-effort message the test's own subscription missed
        np.testing.assert_array_equal(np.asarray(chunk.data), np.concatenate([p.data for p in pieces]))
        assert chunk.header.stamp == pieces[0].header.stamp
        compared += 1
    print(
        f"sim source: {len(chunks)} chunks, {compared} of {len(comparable)} compared with the simulator's, "
        f"{sum(gaps)} frames lost"
    )
    assert compared >= 0.8 * len(comparable)


def test_a_forced_gap_counts_as_dropped_frames_and_a_recording_holds_what_was_published(ros_node, tmp_path):
    fake = ros_node.create_publisher(AudioChunk, "/mic_gap/fake", RELIABLE)
    audio = Topic(
        ros_node, AudioChunk, "/mic_gap/audio", QoSProfile(depth=200, reliability=ReliabilityPolicy.BEST_EFFORT)
    )
    diagnostics = Topic(ros_node, DiagnosticArray, "/diagnostics", 10)
    node = mic_node(
        "mic_gap",
        "source:=sim",
        "sim_topic:=/mic_gap/fake",
        "chunk_frames:=1024",
        f"record_dir:={tmp_path}",
        "record_segment_s:=0.1",
        reliable=False,
    )  # sensor-data QoS, the default
    rng = np.random.default_rng(11)
    t0_ns = 2_000_000_000_000
    try:
        started = call(ros_node, SetBool, "/mic_gap/record", SetBool.Request(data=True))
        assert started.success, started.message
        deadline = time.monotonic() + 10
        while fake.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        index = 0
        for i in range(12):
            if i == 6:
                index += 777  # the gap
            msg = AudioChunk(sample_rate=RATE, channels=1, first_sample_index=index)
            msg.header.stamp = nanoseconds_to_time(t0_ns + frames_to_ns(index, RATE))
            msg.data = rng.uniform(-1, 1, 1024).astype(np.float32).tolist()
            fake.publish(msg)
            index += 1024
            time.sleep(0.03)
        audio.wait_for(lambda: len(audio.messages) >= 12)
        diagnostics.wait_for(lambda: last_counters(diagnostics, "mic_gap").get("chunks") == "12")
        stopped = call(ros_node, SetBool, "/mic_gap/record", SetBool.Request(data=False))
        assert stopped.success, stopped.message
        (publisher,) = ros_node.get_publishers_info_by_topic("/mic_gap/audio")
        assert publisher.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
    finally:
        node.stop()
        for topic in (audio, diagnostics):
            topic.close()
        ros_node.destroy_publisher(fake)
    chunks = audio.messages
    assert [c.first_sample_index for c in chunks] == [1024 * i for i in range(6)] + [
        1024 * i + 777 for i in range(6, 12)
    ]
    assert last_counters(diagnostics, "mic_gap")["dropped_frames"] == "777"

    recording = started.message
    assert stopped.message.startswith(f"{recording}: 12 chunks")
    bagged = [(topic, m) for topic, _, m in read_bag(recording)]
    assert {topic for topic, _ in bagged} == {"/mic_gap/audio"}
    assert len(bagged) == len(chunks) == 12
    for (_, got), sent in zip(bagged, chunks):
        assert got.first_sample_index == sent.first_sample_index
        assert (got.header.stamp.sec, got.header.stamp.nanosec) == (sent.header.stamp.sec, sent.header.stamp.nanosec)
        np.testing.assert_array_equal(got.data, np.asarray(sent.data, dtype=np.float32))


def test_device_source_publishes_what_the_sound_device_heard(ros_node, pulse, tmp_path):  # noqa: F811
    signal = known_signal()
    soundfile.write(
        tmp_path / "known.wav", np.concatenate([np.zeros(LEAD_IN, np.int16), signal]), RATE, subtype="PCM_16"
    )
    audio = Topic(ros_node, AudioChunk, "/mic_device/audio", RELIABLE)
    diagnostics = Topic(ros_node, DiagnosticArray, "/diagnostics", 10)
    # the pulse fixture put PULSE_SERVER, PULSE_SOURCE in os.environ: the node process inherits them
    node = mic_node("mic_device", "source:=device", "device:=pulse", "chunk_frames:=1024")
    try:
        audio.wait_for(lambda: len(audio.messages) >= 20)
        pulse.play(tmp_path / "known.wav")
        handed_over = len(audio.messages)
        audio.wait_for(lambda: len(audio.messages) >= handed_over + 1.5 * RATE / 1024)
        diagnostics.wait_for(lambda: last_counters(diagnostics, "mic_device").get("chunks", "0") != "0")
    finally:
        node.stop()
        for topic in (audio, diagnostics):
            topic.close()
    chunks = audio.messages
    captured = samples_of(chunks)
    reference = signal / 32768.0
    start = int(np.argmax(np.correlate(captured, reference, mode="valid")))
    np.testing.assert_allclose(captured[start : start + len(signal)], reference, atol=1.5 / 32768)
    first = chunks[0].first_sample_index
    assert [c.first_sample_index for c in chunks] == [first + 1024 * i for i in range(len(chunks))]
    steps = np.diff([time_to_nanoseconds(c.header.stamp) for c in chunks]) * 1e-9
    assert np.abs(steps - 1024 / RATE).max() <= 0.005 * 1024 / RATE + 1e-9
    counters = last_counters(diagnostics, "mic_device")
    assert counters["overruns"] == "0" and counters["dropped_frames"] == "0"
    assert abs(int(counters["clock_offset_ns"])) < 1_000_000  # stream.time and the ROS clock: both system time


@pytest.mark.parametrize(
    ("params", "message"),
    [
        (["source:=bogus"], "source must be one of device, file, sim"),
        (["chunk_frames:=4096"], r"bad parameters: chunk_frames must be an integer in \[512, 2048\], got 4096"),
    ],
)
def test_bad_parameters_stop_the_node_with_the_reason(params, message):
    process = NodeProcess.module(NODE, "--ros-args", *[a for p in params for a in ("-p", p)])
    process.wait_for_line(message, timeout=30)
    process.process.wait(timeout=10)
    assert process.process.returncode == 2
