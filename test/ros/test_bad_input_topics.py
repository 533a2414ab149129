"""Bad input on the subscribed topics and the training service: a clear error or a
rate-limited warning, never a dead node, and valid input afterwards still works.

The checks are pure (AudioStreamCheck, JointStateCheck, check_slip) and tested with
hypothesis, derandomised; the nodes are then fed the bad messages over DDS, one process each
for the whole module.
"""

import itertools
import math
import threading
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.qos import (
    DurabilityPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory
from tray_transport_interfaces.msg import AudioChunk, SlipEvent
from tray_transport_interfaces.msg import FrictionModel as FrictionModelMsg
from tray_transport_interfaces.srv import PlanTransport, TrainFrictionModel

from helpers.ros import NodeProcess, Topic, last_counters, last_status, statuses
from ros.test_planner_node import paper_request
from ros.test_trainer_node import call_service, slip_events
from tray_transport.hearing.stream_check import AudioStreamCheck, BadAudio
from tray_transport.learning.alpha_model import train_alpha
from tray_transport.learning.event_log import LoggedSlip, check_slip
from tray_transport.model.description import PAPER_START_POSITIONS, UR_JOINT_NAMES
from tray_transport.model.joint_state import BadJointState, JointStateCheck
from tray_transport.model.trajectory import minimum_jerk
from tray_transport.resources import CONFIG_DIR
from tray_transport.ros.conversions import nanoseconds_to_time, trajectory_to_msg
from tray_transport.ros.qos import SLIP_EVENTS_TOPIC, slip_events_publisher_qos

FS = 44100
samples = st.one_of(st.floats(-1.0, 1.0, width=32), st.sampled_from([math.nan, math.inf, -math.inf]))
chunks = st.tuples(
    st.integers(-2, 3),  # stamp step, ms
    st.sampled_from([FS, FS, FS, 48000, 8000, 0]),
    st.sampled_from([1, 1, 1, 2, 0]),
    st.sampled_from([1024, 1024, 0, 5000, -512, -100000]),  # index step beyond contiguous, frames
    st.lists(samples, max_size=64),
)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(stream=st.lists(chunks, min_size=1, max_size=8), channels=st.sampled_from([0, 1]))
def test_any_audio_stream_is_checked_chunk_by_chunk(stream, channels):
    check = AudioStreamCheck(FS, channels)
    stamp, index, expected_next = 10**9, 10**6, None
    for stamp_step, rate, chans, index_step, data in stream:
        stamp, index = stamp + stamp_step * 10**6, max(0, index + index_step)
        try:
            chunk = check.check(stamp, rate, chans, index, data)
        except BadAudio as error:
            assert str(error)
            continue
        assert rate == FS and chans >= 1 and len(data) % chans == 0 and len(data) > 0
        assert np.all(np.isfinite(chunk.samples)) and len(chunk.samples) == len(data) // chans
        if expected_next is not None and not chunk.restarted:
            assert chunk.gap == index - expected_next >= 0
        expected_next = index + len(chunk.samples)


def test_audio_faults_each_name_their_field():
    check = AudioStreamCheck(FS, 1)
    ok = np.zeros(1024, dtype=np.float32)
    assert check.check(10**9, FS, 1, 0, ok).gap == 0
    for args, reason in [
        ((FS, 1, 1024, ok[:0]), "empty chunk"),
        ((8000, 1, 1024, ok), "sample_rate 8000 Hz; expected 44100"),
        ((FS, 2, 1024, ok), "channels 2; expected 1"),
        ((FS, 1, 1024, np.full(1024, np.nan)), "1024 non-finite samples"),
        ((FS, 1, 512, ok), "first_sample_index 512 repeats frames"),
    ]:
        with pytest.raises(BadAudio, match=reason):
            check.check(2 * 10**9, *args)
    with pytest.raises(BadAudio, match="out of order"):
        check.check(10**9 - 1, FS, 1, 1024, ok)
    assert check.check(2 * 10**9, FS, 1, 3072, ok).gap == 2048  # a dropout of 2048 frames
    assert check.check(3 * 10**9, FS, 1, 0, ok).restarted  # the capture started again
    with pytest.raises(BadAudio, match="whole frames of 2 channels"):
        AudioStreamCheck(FS).check(0, FS, 2, 0, ok[:1023])


joint_names = st.lists(st.sampled_from(list(UR_JOINT_NAMES) + ["gripper", ""]), max_size=8)
values = st.lists(st.one_of(st.floats(-7.0, 7.0), st.sampled_from([math.nan, math.inf])), max_size=8)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(states=st.lists(st.tuples(joint_names, values, values, st.integers(-5, 5)), min_size=1, max_size=6))
def test_any_joint_state_is_used_or_refused_with_a_reason(states):
    check = JointStateCheck(UR_JOINT_NAMES)
    stamp, last = 10**12, None
    for names, positions, velocities, step in states:
        stamp += step * 10**6
        try:
            q, _ = check.check(stamp, names, positions, velocities, arrival=0.0)
        except BadJointState as error:
            assert str(error)
            continue
        assert q.shape == (6,) and np.all(np.isfinite(q))
        assert last is None or stamp >= last
        last = stamp


def test_an_earlier_stamp_after_a_silence_is_a_restarted_publisher():
    check = JointStateCheck(UR_JOINT_NAMES, restart_after=0.5)
    check.check(5 * 10**9, UR_JOINT_NAMES, PAPER_START_POSITIONS, arrival=0.0)
    with pytest.raises(BadJointState, match="out of order"):
        check.check(4 * 10**9, UR_JOINT_NAMES, PAPER_START_POSITIONS, arrival=0.1)
    check.check(10**9, UR_JOINT_NAMES, PAPER_START_POSITIONS, arrival=1.0)  # a simulated clock restarted


def slip(**changes):
    fields = {
        "stamp_ns": 1,
        "onset_ns": 1,
        "object_name": "cube",
        "material": "PLA",
        "mu_s": 0.21,
        "speed": 0.5,
        "acceleration": 1.5,
        "alpha": 0.7,
        "score": math.inf,
    }
    return LoggedSlip(**{**fields, **changes})


@pytest.mark.parametrize(
    "field, value",
    [
        ("speed", math.nan),
        ("speed", -0.1),
        ("acceleration", math.inf),
        ("acceleration", 0.0),
        ("alpha", 0.0),
        ("alpha", -1.0),
        ("mu_s", 0.0),
        ("mu_s", math.nan),
        ("score", math.nan),
    ],
)
def test_an_untrainable_slip_event_names_its_field(field, value):
    check_slip(slip())
    with pytest.raises(ValueError, match=field):
        check_slip(slip(**{field: value}))


# The nodes -------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def nodes(tmp_path_factory):
    data = tmp_path_factory.mktemp("bad_input")
    procs = {
        "detector": NodeProcess.module(
            "tray_transport.ros.slip_detector_node",
            "--ros-args",
            "-p",
            "audio_topic:=/test/mic",
            "-p",
            f"data_dir:={data / 'noise'}",
            "-p",
            "report_period:=0.3",
        ),
        "trainer": NodeProcess.module(
            "tray_transport.ros.trainer_node", "--ros-args", "-p", f"data_dir:={data / 'trainer'}", "-p", "epochs:=200"
        ),
        "planner": NodeProcess.module(
            "tray_transport.ros.planner_node",
            "--ros-args",
            "--params-file",
            str(CONFIG_DIR / "planner.yaml"),
            "-p",
            f"models_dir:={data}",
        ),  # where the test saves its weights
    }
    for name, ready in (
        ("detector", "slip detector up"),
        ("trainer", "trainer up"),
        ("planner", "serving /plan_transport"),
    ):
        procs[name].wait_for_line(ready, timeout=60)
    procs["data"] = data
    yield procs
    for name in ("detector", "trainer", "planner"):
        assert procs[name].stop() == 0, f"{name} did not exit cleanly"


@pytest.fixture(scope="module")
def diagnostics(ros_node):
    """/diagnostics of the module: the detector reports what it hears every 0.3 s."""
    topic = Topic(ros_node, DiagnosticArray, "/diagnostics", 10)
    topic.wait_for(lambda: last_counters(topic, "slip_detector"), about=lambda: "no report of the detector")
    yield topic
    topic.close()


def publisher(node, kind, topic, qos=None):
    pub = node.create_publisher(kind, topic, qos or QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    deadline = time.monotonic() + 20
    while pub.get_subscription_count() == 0:
        assert time.monotonic() < deadline, f"nobody subscribes to {topic}"
        time.sleep(0.02)
    return pub


def chunk(stamp_ns, index, data, rate=FS, channels=1):
    msg = AudioChunk(
        sample_rate=rate, channels=channels, first_sample_index=index, data=np.asarray(data, dtype=np.float32)
    )
    msg.header.stamp = nanoseconds_to_time(stamp_ns)
    return msg


def joint_state(stamp_ns, names=UR_JOINT_NAMES, positions=PAPER_START_POSITIONS):
    msg = JointState(name=list(names), position=[float(p) for p in positions])
    msg.header.stamp = nanoseconds_to_time(stamp_ns)
    return msg


def test_bad_audio_is_dropped_with_a_warning_and_the_stream_goes_on(ros_node, nodes, diagnostics):
    """Refused chunks are warned about and counted, the stream goes on, a gap is reported in
    frames; /diagnostics counts exactly that and says when the audio stops."""
    detector = nodes["detector"]
    added = {"audio_chunks": 3, "audio_chunks_refused": 6, "audio_frames_missing": 2048}  # by what is sent below
    before = last_counters(diagnostics, "slip_detector")
    expected = {key: int(before[key]) + n for key, n in added.items()}
    pub = publisher(ros_node, AudioChunk, "/test/mic", qos_profile_sensor_data)
    ok, t0 = np.zeros(1024), 10**12
    time.sleep(0.5)  # best effort: matched both ways before anything is sent
    pub.publish(chunk(t0, 0, ok))
    for bad in (
        chunk(t0 + 1, 1024, ok, rate=8000),
        chunk(t0 + 2, 1024, ok, channels=0),
        chunk(t0 + 3, 1024, ok[:1023], channels=2),
        chunk(t0 + 4, 1024, []),
        chunk(t0 + 5, 1024, np.full(1024, np.nan)),
        chunk(t0 - 10**6, 1024, ok),
    ):
        time.sleep(0.01)
        pub.publish(bad)
    detector.wait_for_line("dropping an AudioChunk")  # one warning per 2 s: the first reason only
    time.sleep(0.05)
    pub.publish(chunk(t0 + 10**7, 1024, ok))  # contiguous with the first good one: accepted
    pub.publish(chunk(t0 + 2 * 10**7, 4096, ok))  # 2048 frames lost in between
    assert "2048 frames (46.4 ms) missing" in detector.wait_for_line("audio dropout")
    assert detector.alive

    def counted():
        counters = last_counters(diagnostics, "slip_detector")
        return all(int(counters[k]) == v for k, v in expected.items())

    diagnostics.wait_for(
        counted, about=lambda: f"expected {expected}, reported {last_counters(diagnostics, 'slip_detector')}"
    )
    assert any(
        s.level == DiagnosticStatus.WARN and s.message == "2048 audio frames missing"
        for s in statuses(diagnostics, "slip_detector")
    )
    # No audio for 2 s: the microphone is reported unheard.
    diagnostics.wait_for(
        lambda: last_status(diagnostics, "slip_detector").message.startswith("no audio for"), timeout=10
    )
    assert last_status(diagnostics, "slip_detector").level == DiagnosticStatus.WARN


def test_bad_joint_states_and_trajectories_leave_the_detector_running(ros_node, nodes, diagnostics):
    detector = nodes["detector"]
    states = publisher(ros_node, JointState, "/joint_states")
    trajectories = publisher(ros_node, JointTrajectory, "/scaled_joint_trajectory_controller/joint_trajectory")
    t0 = 2 * 10**12
    states.publish(joint_state(t0, names=UR_JOINT_NAMES[:5], positions=PAPER_START_POSITIONS[:5]))
    states.publish(joint_state(t0, positions=[math.nan] * 6))
    assert "name lacks the joints ['wrist_3_joint']" in detector.wait_for_line("ignoring a joint state")
    seen = len(detector.lines)
    trajectories.publish(JointTrajectory(joint_names=list(UR_JOINT_NAMES)))  # empty
    assert "empty trajectory" in detector.wait_for_line("ignoring a trajectory", after=seen)
    move = trajectory_to_msg(minimum_jerk(UR_JOINT_NAMES, PAPER_START_POSITIONS, PAPER_START_POSITIONS, 0.5, 4))
    seen = len(detector.lines)
    trajectories.publish(move)
    assert "no /joint_states yet" in detector.wait_for_line("ignoring a trajectory", after=seen)
    taken = int(last_counters(diagnostics, "slip_detector")["joint_states"])
    states.publish(joint_state(t0))
    diagnostics.wait_for(lambda: int(last_counters(diagnostics, "slip_detector")["joint_states"]) == taken + 1)
    time.sleep(0.7)  # then /joint_states stalls: for over 0.5 s since the detector took the last one
    seen = len(detector.lines)
    trajectories.publish(move)
    assert "/joint_states stalled" in detector.wait_for_line("ignoring a trajectory", after=seen)
    assert detector.alive


def test_bad_joint_states_and_models_leave_the_planner_serving(ros_node, nodes):
    planner = nodes["planner"]
    states = publisher(ros_node, JointState, "/joint_states")
    deadline = time.monotonic() + 20  # the detector subscribes too: wait for the planner's listener as well
    while states.get_subscription_count() < 2:
        assert time.monotonic() < deadline, "the planner does not subscribe to /joint_states"
        time.sleep(0.02)
    current = paper_request(start_from_current_state=True, duration=1.5)
    states.publish(joint_state(3 * 10**12, positions=[math.inf] * 6))
    planner.wait_for_line("ignoring a joint state")  # these, or the detector test's (one warning per 5 s)
    response = call_service(ros_node, PlanTransport, "/plan_transport", current)
    assert not response.success and "/joint_states" in response.message  # none usable, or stalled
    for k in range(10):
        states.publish(joint_state(3 * 10**12 + k * 2 * 10**6))
        time.sleep(0.002)
    states.publish(joint_state(3 * 10**12))  # out of order
    # Then the states go on at 100 Hz, as a driver's do: on a loaded machine the service's discovery
    # and answer may take longer than the planner's 0.5 s staleness limit.
    stop = threading.Event()

    def driver_goes_on() -> None:
        for k in itertools.count(10):
            if stop.is_set():
                return
            states.publish(joint_state(3 * 10**12 + k * 10**7))
            time.sleep(0.01)

    streamer = threading.Thread(target=driver_goes_on, daemon=True)
    streamer.start()
    try:
        response = call_service(ros_node, PlanTransport, "/plan_transport", current)
    finally:
        stop.set()
        streamer.join()
    assert response.success, response.message

    latched = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    models = publisher(ros_node, FrictionModelMsg, "/friction_model", latched)
    good = FrictionModelMsg(name="pla", speeds=[0.0, 1.0], alphas=[1.0, 0.7])
    speeds = np.linspace(0.1, 0.9, 12)
    weights = train_alpha(
        speeds, 1.0 - 0.3 * speeds, name="net", material="PLA", mu_s=0.21, version=1, provenance="test", epochs=50
    ).save(nodes["data"] / "net_v1.pt")
    models.publish(good)
    planner.wait_for_line("friction model 'pla' v0")
    before = call_service(ros_node, PlanTransport, "/plan_transport", paper_request("pla", duration=1.5))
    seen = len(planner.lines)
    for bad in (
        FrictionModelMsg(name="pla", speeds=[], alphas=[]),
        FrictionModelMsg(name="pla", speeds=[0.0, 1.0], alphas=[math.nan, 1.0]),
        FrictionModelMsg(name="pla", weights_path=str(nodes["data"])),
        FrictionModelMsg(name="coulomb", speeds=[0.0, 1.0], alphas=[1.0, 1.0]),
    ):
        models.publish(bad)
    models.publish(FrictionModelMsg(name="net", weights_path=str(weights)))  # weights without a sampled curve
    planner.wait_for_line("friction model 'net' v0", after=seen)
    assert sum("ignoring" in line and "friction model" in line for line in planner.lines[seen:]) == 4
    after = call_service(ros_node, PlanTransport, "/plan_transport", paper_request("pla", duration=1.5))
    assert before.success and after.min_friction_margin == pytest.approx(before.min_friction_margin, abs=1e-9)
    assert planner.alive


def train(node, name="pla", mu_s=0.21):
    request = TrainFrictionModel.Request(name=name, material="PLA", mu_s=mu_s)
    return call_service(node, TrainFrictionModel, "/train_friction_model", request, timeout=120)


def test_bad_slip_events_are_not_logged_and_good_ones_are(ros_node, nodes):
    trainer = nodes["trainer"]
    pub = publisher(ros_node, SlipEvent, SLIP_EVENTS_TOPIC, slip_events_publisher_qos())  # what the trainer matches
    pub.publish(SlipEvent(object_name="cube", mu_s=0.21, speed=math.nan))
    pub.publish(SlipEvent(object_name="cube", mu_s=0.0, speed=0.3))
    assert "speed must be finite" in trainer.wait_for_line("not logging a slip event")
    for event in slip_events(12):
        pub.publish(event)
    deadline = time.monotonic() + 20
    while not (response := train(ros_node)).success:
        assert time.monotonic() < deadline, response.message
        time.sleep(0.2)
    assert response.model.num_training_samples == 12  # the two bad events were not logged


BAD_NAMES = ["", "none", "learned", "a/b", "../escape", "x" * 300, " pla", "pla\n", ".hidden", "pla*", "glas\u00e9"]


@pytest.mark.parametrize("name", BAD_NAMES)
def test_a_bad_model_name_is_refused(ros_node, nodes, name):
    response = train(ros_node, name=name)
    assert not response.success and "model name" in response.message
    assert nodes["trainer"].alive


@settings(max_examples=12, deadline=None, derandomize=True)
@given(
    mu_s=st.one_of(
        st.floats(allow_nan=True, allow_infinity=True).filter(lambda m: not 0.0 < m <= 2.0),
        st.sampled_from([0.0, -0.0, 2.0000001, math.nan]),
    )
)
def test_any_bad_mu_s_is_refused(ros_node, nodes, mu_s):
    response = train(ros_node, mu_s=mu_s)
    assert not response.success and "mu_s must be in (0, 2]" in response.message


def test_training_still_succeeds_after_the_bad_requests(ros_node, nodes):
    response = train(ros_node, name="pla-2.b")
    assert response.success, response.message
    assert nodes["trainer"].alive
