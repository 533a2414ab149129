"""Faults: kill -9 of any node mid-operation (the others keep running and recover when it
returns), a stalled /joint_states, a corrupt model file, a plan over its time limit.

Recovery times are printed (run with -s to see them)."""

import signal
import time

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros_helpers import NodeProcess
from test_planner_node import paper_request
from test_trainer_node import call_service, slip_events
from tray_transport_interfaces.msg import FrictionModel as FrictionModelMsg
from tray_transport_interfaces.msg import SlipEvent, TransportObject
from tray_transport_interfaces.srv import PlanTransport

from tray_transport.description import CONFIG_DIR, PAPER_START_POSITIONS
from tray_transport.event_log import SlipLog
from tray_transport.friction import FrictionModel, TransportedObject
from tray_transport.learning import train_alpha
from tray_transport.nodes.driver_client import DriverClient
from tray_transport.planner import PlannerSettings, TransportPlanner, TransportProblem
from tray_transport.robot import TrayRobot, level_tray_pose

DRIVER = ("tray_transport.nodes.mock_ur5e_driver",)
PLANNER = ("tray_transport.nodes.planner_node", "--ros-args", "--params-file", str(CONFIG_DIR / "planner.yaml"))


def trainer_args(data_dir):
    return ("tray_transport.nodes.trainer_node", "--ros-args", "-p", f"data_dir:={data_dir}", "-p", "epochs:=200")


def detector_args(data_dir):
    return ("tray_transport.nodes.slip_detector_node", "--ros-args", "-p", "audio_topic:=/mock/contact_mic",
            "-p", f"data_dir:={data_dir}")


READY = {"mock_ur5e_driver": "mock ur5e driver up", "planner_node": "serving /plan_transport",
         "trainer_node": "trainer up", "slip_detector_node": "slip detector up"}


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
    model = train_alpha(speeds, 1.0 - 0.3 * speeds, name="pla", material="PLA", mu_s=0.21, version=1,
                        provenance="test", epochs=100)
    model.save(data / "trainer" / "models" / "pla_v1.pt")
    (data / "trainer" / "models" / "pla_v2.pt").write_bytes(b"not a model")
    procs = {
        "driver": start(DRIVER), "planner": start(PLANNER),
        "trainer": start(trainer_args(data / "trainer")), "detector": start(detector_args(data / "noise")),
    }
    for process in procs.values():
        process.wait_for_line(process.ready_line, timeout=60)
    procs["data"] = data
    yield procs
    for name in ("detector", "trainer", "planner", "driver"):
        procs[name].stop()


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
    publisher.publish(FrictionModelMsg(name="pla", version=3, weights_path=str(cell["data"] / "trainer" / "models" / "pla_v2.pt")))
    assert "the previous one stays" in cell["planner"].wait_for_line("ignoring friction model 'pla'", after=seen)
    after = plan(ros_node, request("learned"))
    assert after.success and after.min_friction_margin == pytest.approx(before.min_friction_margin, abs=1e-9)
    ros_node.destroy_publisher(publisher)


def test_kill_9_of_the_driver_stalls_joint_states_and_the_planner_recovers(ros_node, cell):
    client = DriverClient(ros_node)
    client.wait_for_joint_state(timeout=30)
    current = request(start_from_current_state=True)
    assert plan(ros_node, current).success
    kill_9(cell["driver"])
    time.sleep(0.7)  # past the planner's joint_state_timeout (0.5 s)
    stalled = plan(ros_node, current)
    assert not stalled.success and "s old" in stalled.message and "is the driver running" in stalled.message
    assert plan(ros_node, request()).success, "the planner must keep planning from given poses"
    assert all_alive(cell, "planner", "trainer", "detector")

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
    print(f"\ndriver kill -9: node up {started:.2f} s, /joint_states again {streaming:.2f} s, "
          f"planning from the current state again {time.monotonic() - restarted_at:.2f} s after the restart")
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
    assert all_alive(cell, "driver", "trainer", "detector")
    restarted_at = time.monotonic()
    cell["planner"] = start(PLANNER)
    response = until_answered(ros_node, request())
    assert response.success, response.message
    print(f"\nplanner kill -9: serving again {time.monotonic() - restarted_at:.2f} s after the restart")
    cell["planner"].wait_for_line("friction model 'pla' v1", timeout=20)  # transient local: the model is back


def test_kill_9_of_the_trainer_mid_write_loses_no_logged_event(ros_node, cell):
    log_path = cell["data"] / "trainer" / "slip_events.jsonl"
    publisher = ros_node.create_publisher(SlipEvent, "/slip_events", QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    deadline = time.monotonic() + 20
    while publisher.get_subscription_count() == 0:
        assert time.monotonic() < deadline
        time.sleep(0.02)
    events = list(slip_events(400, seed=3))
    for i, event in enumerate(events):
        event.header.stamp.sec = 1000 + i
    for event in events[:200]:
        publisher.publish(event)
    while len(SlipLog.read(log_path)[0]) < 60:  # the trainer is writing now
        time.sleep(0.001)
    kill_9(cell["trainer"])
    logged, torn = SlipLog.read(log_path)
    assert 60 <= len(logged) and torn <= 1
    assert [e.stamp_ns for e in logged] == [int((1000 + i) * 1e9) for i in range(len(logged))]

    restarted_at = time.monotonic()
    cell["trainer"] = start(trainer_args(cell["data"] / "trainer"))
    line = cell["trainer"].wait_for_line("trainer up", timeout=60)
    assert f"{len(logged)} slip events" in line
    deadline = time.monotonic() + 30
    while publisher.get_subscription_count() == 0 or not cell["trainer"].alive:
        assert time.monotonic() < deadline
        time.sleep(0.02)
    time.sleep(0.5)  # matched both ways
    up = time.monotonic() - restarted_at
    for event in events[200:]:
        publisher.publish(event)
    deadline = time.monotonic() + 20
    while len(SlipLog.read(log_path)[0]) < len(logged) + 200:
        assert time.monotonic() < deadline, "events after the restart not logged"
        time.sleep(0.05)
    after, _ = SlipLog.read(log_path)
    assert after[: len(logged)] == logged, "an event logged before the kill was lost or changed"
    assert [e.stamp_ns for e in after[len(logged) :]] == [int((1200 + i) * 1e9) for i in range(200)]
    print(f"\ntrainer kill -9 mid-write: {len(logged)} of 200 events logged before the kill, all {len(logged)} kept "
          f"({torn} torn line skipped), logging again {up:.2f} s after the restart")
    ros_node.destroy_publisher(publisher)


def test_kill_9_of_the_detector_and_it_comes_back(cell):
    kill_9(cell["detector"])
    time.sleep(0.3)
    assert all_alive(cell, "driver", "planner", "trainer")
    restarted_at = time.monotonic()
    cell["detector"] = start(detector_args(cell["data"] / "noise"))
    cell["detector"].wait_for_line("slip detector up", timeout=60)
    print(f"\ndetector kill -9: up again {time.monotonic() - restarted_at:.2f} s after the restart")
    time.sleep(0.5)  # audio from the driver flows in: nothing is wrong with it
    assert cell["detector"].alive
    assert not any("dropping an AudioChunk" in line for line in cell["detector"].lines)


def test_a_plan_over_its_time_limit_fails_clearly_and_on_time():
    robot = TrayRobot()
    q0 = np.array(PAPER_START_POSITIONS)
    q_goal = robot.ik_tray_nearest(level_tray_pose((0.15, 0.80, 0.20)), seed=q0)
    objects = [TransportedObject(f"o{i}", (0.05 * np.cos(i), 0.05 * np.sin(i), 0.025), 0.21) for i in range(4)]
    for limit in (0.05, 0.2):
        planner = TransportPlanner(robot, PlannerSettings(max_planning_time=limit))
        started = time.perf_counter()
        result = planner.plan(TransportProblem(q0, q_goal, objects, FrictionModel.coulomb()))
        elapsed = time.perf_counter() - started
        print(f"\nplanning time limit {limit} s: failed after {elapsed:.3f} s")
        assert not result.success and "planning time limit reached" in result.message
        assert elapsed <= limit + 0.15  # one SQP iteration past the deadline at most, on a loaded 2-core machine
