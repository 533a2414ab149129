"""Faults: kill -9 of any node mid-operation (the others keep running and recover when it
returns), slip events published while the trainer is down, a stalled /joint_states, a
corrupt model file, a plan over its time limit.

The cell is wired as the mock workcell launch file wires it: driver -> mic_capture_node (sim
source) -> slip detector. Recovery times are printed (run with -s to see them).

Deadlines: this runs on a shared 2-core machine where a node takes 1-3 s to start and DDS
matching after a restart a few s more; the waits below are for conditions, with deadlines
(30-60 s) far above what a working system needs, so they only fail when the property does.
"""

import collections
import re
import signal
import time
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.srv import GetParameters
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import SetBool
from tray_transport_interfaces.msg import AudioChunk, SlipEvent, TransportObject
from tray_transport_interfaces.msg import FrictionModel as FrictionModelMsg
from tray_transport_interfaces.srv import PlanTransport

from helpers.ros import NodeProcess, Topic, counters, last_counters, statuses
from ros.test_planner_node import paper_request
from ros.test_trainer_node import call_service, slip_events
from tray_transport.data.recording import bag_paths, read_bag
from tray_transport.learning.alpha_model import train_alpha
from tray_transport.learning.event_log import SlipLog
from tray_transport.model.description import PAPER_START_POSITIONS
from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import TrayRobot, level_tray_pose
from tray_transport.physics.friction import FrictionModel
from tray_transport.planning import PlannerSettings, TransportPlanner, TransportProblem
from tray_transport.resources import CONFIG_DIR
from tray_transport.ros.driver_client import DriverClient
from tray_transport.ros.qos import SLIP_EVENTS_TOPIC, slip_events_publisher_qos

DRIVER = ("tray_transport.ros.mock_ur5e_driver_node",)


def planner_args(data_dir):  # weights only from the trainer's models directory
    return (
        "tray_transport.ros.planner_node",
        "--ros-args",
        "--params-file",
        str(CONFIG_DIR / "planner.yaml"),
        "-p",
        f"models_dir:={data_dir / 'trainer' / 'models'}",
    )


def trainer_args(data_dir):
    return ("tray_transport.ros.trainer_node", "--ros-args", "-p", f"data_dir:={data_dir}", "-p", "epochs:=200")


def detector_args(data_dir):
    return (
        "tray_transport.ros.slip_detector_node",
        "--ros-args",
        "-p",
        "audio_topic:=/audio/contact_mic",
        "-p",
        f"data_dir:={data_dir}",
        "-p",
        "report_period:=0.5",
    )


def mic_args(record_dir):
    """The simulator's microphone re-chunked onto /audio/contact_mic (sensor-data QoS), as in the mock launch."""
    return (
        "tray_transport.ros.mic_capture_node",
        "--ros-args",
        "-p",
        "source:=sim",
        "-p",
        "sim_topic:=/mock/contact_mic",
        "-p",
        f"record_dir:={record_dir}",
        "-p",
        "record_segment_s:=0.5",
        "-p",
        "report_period:=1.0",
    )


READY = {
    "mock_ur5e_driver_node": "mock ur5e driver up",
    "planner_node": "serving /plan_transport",
    "trainer_node": "trainer up",
    "slip_detector_node": "slip detector up",
    "mic_capture_node": "mic capture up",
}
RATE = 44100  # Hz, the simulated contact microphone


def start(args):
    process = NodeProcess.module(*args)
    process.ready_line = READY[args[0].rsplit(".", 1)[-1]]
    return process


def kill_9(process):
    process.process.send_signal(signal.SIGKILL)
    process.process.wait(timeout=10)


@pytest.fixture(scope="module")
def cell(tmp_path_factory):
    data = tmp_path_factory.mktemp("faults")
    # A saved model v1 and a corrupt v2 beside it: the trainer must republish v1.
    speeds = np.linspace(0.1, 0.9, 12)
    model = train_alpha(
        speeds, 1.0 - 0.3 * speeds, name="pla", material="PLA", mu_s=0.21, version=1, provenance="test", epochs=100
    )
    model.save(data / "trainer" / "models" / "pla_v1.pt")
    (data / "trainer" / "models" / "pla_v2.pt").write_bytes(b"not a model")
    procs = {
        "driver": start(DRIVER),
        "planner": start(planner_args(data)),
        "mic": start(mic_args(data / "recordings")),
        "trainer": start(trainer_args(data / "trainer")),
        "detector": start(detector_args(data / "noise")),
    }
    for process in procs.values():
        process.wait_for_line(process.ready_line, timeout=60)
    procs["data"] = data
    yield procs
    for name in ("detector", "mic", "trainer", "planner", "driver"):
        procs[name].stop()


@pytest.fixture(scope="module")
def reports(ros_node):
    """/diagnostics of the module: the detector reports what it hears every 0.5 s."""
    topic = Topic(ros_node, DiagnosticArray, "/diagnostics", 50)
    yield topic
    topic.close()


def detector_heard(reports: Topic, after: int = 0) -> list[dict[str, str]]:
    """The slip detector's counters in each /diagnostics report from index `after` on."""
    return [counters(status) for status in statuses(reports, "slip_detector", after)]


def request(friction_model="coulomb", **changes):
    """The paper's task at a fixed 1.5 s (one SQP: cheap on a loaded machine)."""
    return paper_request(friction_model, duration=1.5, **changes)


def plan(node, req, timeout=30.0):
    return call_service(node, PlanTransport, "/plan_transport", req, timeout)


def until_answered(node, req, within=60.0):
    """A restarted server is matched only after a while: retry (as any client must) until it answers."""
    deadline = time.monotonic() + within
    while True:
        try:
            return plan(node, req, timeout=5.0)
        except AssertionError:
            assert time.monotonic() < deadline, "no answer from a restarted /plan_transport"


def all_alive(cell, *names):
    return all(cell[name].alive for name in names)


def wait_until(condition, within, what):
    """Polls `condition` until it holds; fails with `what` after `within` s."""
    deadline = time.monotonic() + within
    while not condition():
        assert time.monotonic() < deadline, f"{what} (waited {within} s)"
        time.sleep(0.02)


def qos_of(infos, node_name):
    """The QoS of a node's endpoints (a killed node's may linger until its DDS lease ends: all of them)."""
    profiles = {(i.qos_profile.reliability, i.qos_profile.durability) for i in infos if i.node_name == node_name}
    assert len(profiles) == 1, f"{node_name}: {profiles} among {[(i.node_name, i.node_namespace) for i in infos]}"
    return profiles.pop()


def test_slip_events_qos_lets_a_restarted_trainer_catch_up(ros_node, cell):
    """The detector keeps its events for late joiners and the trainer asks for them; the
    simulator's ground truth (/mock/slip_onsets) stays volatile, as its subscribers expect."""

    def endpoints():
        pubs = ros_node.get_publishers_info_by_topic(SLIP_EVENTS_TOPIC)
        subs = ros_node.get_subscriptions_info_by_topic(SLIP_EVENTS_TOPIC)
        truth = ros_node.get_publishers_info_by_topic("/mock/slip_onsets")
        return pubs, subs, truth

    def named():  # an endpoint may be seen before its node's name (_NODE_NAME_UNKNOWN_ until then)
        pubs, subs, truth = endpoints()
        return all(
            any(i.node_name == name for i in infos)
            for infos, name in ((pubs, "slip_detector"), (subs, "trainer"), (truth, "mock_ur5e_driver"))
        )

    wait_until(named, 30, "the detector, the trainer or the driver not discovered")
    pubs, subs, truth = endpoints()
    durable = (ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL)
    assert qos_of(pubs, "slip_detector") == durable and qos_of(subs, "trainer") == durable
    assert qos_of(truth, "mock_ur5e_driver") == (ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE)


def test_the_trainer_republishes_the_last_readable_model(cell):
    trainer = cell["trainer"]
    assert any("skipping saved model" in line and "pla_v2.pt" in line for line in trainer.lines)
    assert "1 saved models republished" in trainer.wait_for_line("trainer up")
    cell["planner"].wait_for_line("friction model 'pla' v1", timeout=20)


def test_a_corrupt_model_file_leaves_the_previous_model_in_force(ros_node, cell):
    before = plan(ros_node, request("learned"))
    assert before.success, before.message
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    publisher = ros_node.create_publisher(FrictionModelMsg, "/friction_model", latched)
    seen = len(cell["planner"].lines)
    publisher.publish(
        FrictionModelMsg(name="pla", version=3, weights_path=str(cell["data"] / "trainer" / "models" / "pla_v2.pt"))
    )
    assert "the previous one stays" in cell["planner"].wait_for_line("ignoring friction model 'pla'", after=seen)
    after = plan(ros_node, request("learned"))
    assert after.success and after.min_friction_margin == pytest.approx(before.min_friction_margin, abs=1e-9)
    ros_node.destroy_publisher(publisher)


def test_kill_9_of_the_driver_stalls_joint_states_and_the_planner_recovers(ros_node, cell):
    client = DriverClient(ros_node)
    client.wait_for_joint_state(timeout=30)
    current = request(start_from_current_state=True)
    # The planner's own /joint_states may match after the test's, or lag 0.5 s on the loaded
    # machine: until it plans from the current state (as after the restart below), 30 s at most.
    deadline = time.monotonic() + 30
    while not (first := plan(ros_node, current)).success:
        assert "current state asked for" in first.message and time.monotonic() < deadline, first.message
        time.sleep(0.05)
    kill_9(cell["driver"])
    time.sleep(0.7)  # past the planner's joint_state_timeout (0.5 s)
    stalled = plan(ros_node, current)
    assert not stalled.success and "s old" in stalled.message and "is the driver running" in stalled.message
    assert plan(ros_node, request()).success, "the planner must keep planning from given poses"
    assert all_alive(cell, "planner", "mic", "trainer", "detector")

    restarted_at = time.monotonic()
    cell["driver"] = start(DRIVER)
    cell["driver"].wait_for_line(cell["driver"].ready_line, timeout=60)
    started = time.monotonic() - restarted_at
    latest = client.record.latest()[0]
    while client.record.latest()[0] == latest:
        assert time.monotonic() - restarted_at < 30, "no /joint_states from the restarted driver"
        time.sleep(0.01)
    streaming = time.monotonic() - restarted_at
    while not (again := plan(ros_node, current)).success:  # until the planner has matched the new driver
        assert "s old" in again.message and time.monotonic() - restarted_at < 30, again.message
        time.sleep(0.05)
    print(
        f"\ndriver kill -9: node up {started:.2f} s, /joint_states again {streaming:.2f} s, "
        f"planning from the current state again {time.monotonic() - restarted_at:.2f} s after the restart"
    )
    np.testing.assert_allclose(client.record.latest()[1], PAPER_START_POSITIONS, atol=1e-9)


def test_kill_9_of_the_planner_mid_plan_and_it_serves_again(ros_node, cell):
    client = ros_node.create_client(PlanTransport, "/plan_transport")
    assert client.wait_for_service(timeout_sec=10)
    seen = len(cell["planner"].lines)
    long_plan = paper_request()
    long_plan.objects = [TransportObject(name=f"o{i}", mass=0.05, mu_s=0.21) for i in range(4)]  # 0.4-0.6 s
    pending = client.call_async(long_plan)
    time.sleep(0.1)
    kill_9(cell["planner"])
    assert not any("planned 'coulomb'" in line for line in cell["planner"].lines[seen:]), "killed too late"
    time.sleep(0.5)
    assert not pending.done()  # the caller's timeout is the only answer a killed server gives
    ros_node.destroy_client(client)
    assert all_alive(cell, "driver", "mic", "trainer", "detector")
    restarted_at = time.monotonic()
    cell["planner"] = start(planner_args(cell["data"]))
    response = until_answered(ros_node, request())
    assert response.success, response.message
    print(f"\nplanner kill -9: serving again {time.monotonic() - restarted_at:.2f} s after the restart")
    cell["planner"].wait_for_line("friction model 'pla' v1", timeout=20)  # transient local: the model is back


def test_kill_9_of_the_trainer_mid_write_loses_no_event_and_logs_none_twice(ros_node, cell):
    """200 events, the trainer killed while logging them, 100 more while it is down, 100 after
    its restart: each of the 400 is in the log exactly once, in order, the ones logged before
    the kill untouched. The stand-in publisher offers the detector's QoS (same helper)."""
    log_path = cell["data"] / "trainer" / "slip_events.jsonl"
    publisher = ros_node.create_publisher(SlipEvent, SLIP_EVENTS_TOPIC, slip_events_publisher_qos())
    wait_until(lambda: publisher.get_subscription_count() > 0, 30, "the trainer does not subscribe")
    events = list(slip_events(400, seed=3))
    for i, event in enumerate(events):
        event.header.stamp.sec = 1000 + i
    for event in events[:200]:
        publisher.publish(event)
    wait_until(lambda: len(SlipLog.read(log_path)[0]) >= 60, 30, "the trainer is not logging")  # it is writing now
    kill_9(cell["trainer"])
    logged, torn = SlipLog.read(log_path)
    assert 60 <= len(logged) and torn <= 1
    assert [e.stamp_ns for e in logged] == [int((1000 + i) * 1e9) for i in range(len(logged))]
    for event in events[200:300]:  # nobody is logging these
        publisher.publish(event)

    restarted_at = time.monotonic()
    cell["trainer"] = start(trainer_args(cell["data"] / "trainer"))
    line = cell["trainer"].wait_for_line("trainer up", timeout=60)
    assert f"{len(logged)} slip events" in line
    up = time.monotonic() - restarted_at
    # On matching, the publisher's history (all 300 so far) comes: the missed ones are logged,
    # the ones logged before the kill skipped.
    wait_until(lambda: len(SlipLog.read(log_path)[0]) >= 300, 60, "the events missed while down were not logged")
    caught_up = time.monotonic() - restarted_at
    for event in events[300:]:
        publisher.publish(event)
    # One writer's samples arrive in order: once the last one is logged, any duplicate of the
    # history would be in the log already.
    wait_until(lambda: len(SlipLog.read(log_path)[0]) >= 400, 30, "events after the restart not logged")
    after, torn_after = SlipLog.read(log_path)
    assert after[: len(logged)] == logged, "an event logged before the kill was lost or changed"
    stamps = [e.stamp_ns for e in after]
    twice = [s for s, n in collections.Counter(stamps).items() if n > 1]
    assert not twice, f"{len(twice)} events logged twice"
    assert stamps == [int((1000 + i) * 1e9) for i in range(400)], "an event was lost or logged out of order"
    assert torn_after == torn
    assert "already in the log not logged again" in cell["trainer"].wait_for_line("already in the log", timeout=10)
    print(
        f"\ntrainer kill -9 mid-write: {len(logged)} of 200 events logged before the kill, all kept ({torn} torn line "
        f"skipped); the {300 - len(logged)} missed (100 published while down) logged once {caught_up:.2f} s after the "
        f"restart (node up {up:.2f} s), none twice"
    )
    ros_node.destroy_publisher(publisher)


def test_kill_9_of_the_detector_and_it_comes_back(cell, reports):
    kill_9(cell["detector"])
    time.sleep(0.3)
    assert all_alive(cell, "driver", "planner", "mic", "trainer")
    seen = len(reports.messages)
    restarted_at = time.monotonic()
    cell["detector"] = start(detector_args(cell["data"] / "noise"))
    cell["detector"].wait_for_line("slip detector up", timeout=60)
    up = time.monotonic() - restarted_at
    # It hears the microphone again: its reports count new chunks (its counters start at 0).
    reports.wait_for(
        lambda: any(int(c["audio_chunks"]) > 0 for c in detector_heard(reports, seen)),
        timeout=30,
        about=lambda: f"the restarted detector reported {detector_heard(reports, seen)}",
    )
    print(
        f"\ndetector kill -9: up again {up:.2f} s, "
        f"hearing audio {time.monotonic() - restarted_at:.2f} s after the restart"
    )
    assert cell["detector"].alive
    assert not any("dropping an AudioChunk" in line for line in cell["detector"].lines)


def test_kill_9_of_the_microphone_mid_recording_and_it_comes_back(ros_node, cell, reports):
    """kill -9 of mic_capture_node while it streams to the detector and records: the others
    keep running and answering, the recording's closed segments stay readable, and after the
    restart audio flows again and the detector processes it (it reports the gap the kill left)."""
    arrivals = []  # (time.monotonic(), first_sample_index) of the chunks on /audio/contact_mic
    audio = ros_node.create_subscription(
        AudioChunk,
        "/audio/contact_mic",
        lambda m: arrivals.append((time.monotonic(), m.first_sample_index)),
        QoSProfile(depth=500, reliability=ReliabilityPolicy.BEST_EFFORT),  # as the microphone publishes
    )
    wait_until(lambda: len(arrivals) >= 20, 30, "no audio from mic_capture_node")
    # The detector hears the microphone (its last report counts chunks, the latest under 1 s old).
    reports.wait_for(
        lambda: (
            (heard := detector_heard(reports))
            and int(heard[-1]["audio_chunks"]) > 0
            and float(heard[-1]["audio_age_s"]) < 1.0
        ),
        timeout=30,
        about=lambda: f"the detector reported {detector_heard(reports)[-1:]}",
    )
    started = call_service(ros_node, SetBool, "/mic_capture/record", SetBool.Request(data=True))
    assert started.success, started.message
    folder = Path(started.message)

    def closed_segments():
        return [p for p in folder.glob("segment_*") if p.is_dir() and not p.name.endswith(".partial")]

    wait_until(lambda: len(closed_segments()) >= 3, 30, "the recording closed no 3 segments of 0.5 s")
    kill_9(cell["mic"])
    killed_at = time.monotonic()
    last_index = max(index for _, index in arrivals)
    missing_before = int(last_counters(reports, "slip_detector")["audio_frames_missing"])

    # The recording: every segment closed before the kill reads back, the audio in it contiguous.
    segments = bag_paths(folder)
    assert len(segments) >= 3
    for segment in segments:
        chunks = [m for topic, _, m in read_bag(segment) if topic == "/audio/contact_mic"]
        assert chunks, f"{segment.name} is empty"
        indices = [c.first_sample_index for c in chunks]
        assert indices == sorted(set(indices))
    recorded = [m.first_sample_index for _, _, m in read_bag(folder)]
    assert recorded == sorted(set(recorded)), "the segments do not follow each other"

    # The others keep running and answering. 2 s: more than the detector's 2 s throttle of its
    # dropout warning, so the gap after the restart is reported even if a chunk was lost before.
    time.sleep(2.0)
    assert all_alive(cell, "driver", "planner", "trainer", "detector")
    answer = call_service(
        ros_node, GetParameters, "/slip_detector/get_parameters", GetParameters.Request(names=["object_name"])
    )
    assert answer.values[0].string_value == "object"
    assert plan(ros_node, request()).success

    seen = len(cell["detector"].lines)
    restarted_at = time.monotonic()
    cell["mic"] = start(mic_args(cell["data"] / "recordings"))
    cell["mic"].wait_for_line(cell["mic"].ready_line, timeout=60)
    up = time.monotonic() - restarted_at
    wait_until(lambda: arrivals[-1][0] > restarted_at, 30, "no audio from the restarted mic_capture_node")
    flowing = time.monotonic() - restarted_at
    # The detector heard the restarted stream: its first chunk comes after the frames the kill cost,
    # counted on /diagnostics and warned about in its log.
    reports.wait_for(
        lambda: int(last_counters(reports, "slip_detector")["audio_frames_missing"]) >= missing_before + RATE,
        timeout=30,
        about=lambda: f"the detector reported {last_counters(reports, 'slip_detector')}",
    )
    line = cell["detector"].wait_for_line(r"audio dropout: \d+ frames", timeout=30, after=seen)
    heard = time.monotonic() - restarted_at
    missing = int(re.search(r"audio dropout: (\d+) frames", line)[1])
    first_after = int(re.search(r"first_sample_index (\d+)", line)[1])
    # Down for over 2 s of wall time: at least 1 s of the simulator's audio, even if it lags on a loaded machine.
    assert first_after > last_index and missing >= RATE
    assert all_alive(cell, "driver", "planner", "trainer", "detector")
    print(
        f"\nmic_capture kill -9: {len(segments)} closed segments ({len(recorded)} chunks) readable; "
        f"node up {up:.2f} s, audio again {flowing:.2f} s, the detector on it {heard:.2f} s after the restart "
        f"({missing / RATE:.2f} s of audio missed, {time.monotonic() - killed_at:.2f} s since the kill)"
    )
    ros_node.destroy_subscription(audio)


def test_a_plan_over_its_time_limit_ends_on_time_with_the_best_it_found():
    robot = TrayRobot()
    q0 = np.array(PAPER_START_POSITIONS)
    q_goal = robot.ik_tray_nearest(level_tray_pose((0.15, 0.80, 0.20)), seed=q0)
    objects = [TransportedObject(f"o{i}", (0.05 * np.cos(i), 0.05 * np.sin(i), 0.025), 0.21) for i in range(4)]
    for limit in (0.05, 0.2):
        planner = TransportPlanner(robot, PlannerSettings(max_planning_time=limit))
        started = time.perf_counter()
        result = planner.plan(TransportProblem(q0, q_goal, objects, FrictionModel.coulomb()))
        elapsed = time.perf_counter() - started
        print(f"\nplanning time limit {limit} s: answered after {elapsed:.3f} s: {result.message}")
        # The fastest verified trajectory found so far, flagged; a failure only when none was found.
        if result.success:
            assert not result.time_optimal and "not proven time-optimal" in result.message
            assert result.duration_infeasible_below < result.duration
        else:
            assert "before any feasible trajectory was found" in result.message
        assert elapsed <= limit + 0.15  # one QP past the deadline at most, on a loaded 2-core machine
