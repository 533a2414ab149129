"""trainer_node with planner_node, in separate processes: log, train, plan again; crash safety."""

import signal
import time

import numpy as np
import pytest
from tray_transport_interfaces.msg import SlipEvent
from tray_transport_interfaces.srv import PlanTransport, TrainFrictionModel

from helpers.ros import NodeProcess
from ros.test_planner_node import call, paper_request
from tray_transport.learning.event_log import SlipLog
from tray_transport.resources import CONFIG_DIR
from tray_transport.ros.qos import SLIP_EVENTS_TOPIC, slip_events_publisher_qos
from tray_transport.sim.tray_physics import VibrationModel

N_EVENTS = 30


def start_trainer(data_dir):
    process = NodeProcess.module(
        "tray_transport.ros.trainer_node", "--ros-args", "-p", f"data_dir:={data_dir}", "-p", "epochs:=800"
    )
    process.wait_for_line("trainer up", timeout=30)
    return process


@pytest.fixture(scope="module")
def processes(tmp_path_factory):
    data_dir = tmp_path_factory.mktemp("trainer")
    # The planner reads weights only from the trainer's models directory.
    planner = NodeProcess.module(
        "tray_transport.ros.planner_node",
        "--ros-args",
        "--params-file",
        str(CONFIG_DIR / "planner.yaml"),
        "-p",
        f"models_dir:={data_dir / 'models'}",
    )
    planner.wait_for_line("serving /plan_transport", timeout=30)
    trainer = start_trainer(data_dir)
    state = {"planner": planner, "trainer": trainer, "data_dir": data_dir}
    yield state
    state["trainer"].stop()
    planner.stop()


def slip_events(n=N_EVENTS, seed=0):
    rng = np.random.default_rng(seed)
    vibration = VibrationModel()
    for i in range(n):
        speed = float(rng.uniform(0.15, 0.9))
        alpha = float(vibration.alpha_true(speed, 0.21)) + 0.01 * float(rng.standard_normal())
        event = SlipEvent(object_name="cube", material="PLA", mu_s=0.21, speed=speed, score=5.0)
        event.acceleration = alpha * 0.21 * 9.81
        event.alpha = alpha
        event.header.stamp.sec = 100 + i
        yield event


def train(node, **fields):
    request = TrainFrictionModel.Request(name="pla", material="PLA", mu_s=0.21)
    for key, value in fields.items():
        setattr(request, key, value)
    return call_service(node, TrainFrictionModel, "/train_friction_model", request, timeout=120)


def call_service(node, kind, name, request, timeout=30.0):
    client = node.create_client(kind, name)
    assert client.wait_for_service(timeout_sec=30)
    try:
        return call(client, request, timeout)
    finally:
        node.destroy_client(client)


def test_events_are_logged_trained_and_the_planner_slows_down(ros_node, processes):
    # The detector's QoS (transient local): the trainer's transient-local subscription matches no volatile publisher.
    publisher = ros_node.create_publisher(SlipEvent, SLIP_EVENTS_TOPIC, slip_events_publisher_qos())
    deadline = time.monotonic() + 20
    while publisher.get_subscription_count() == 0:
        assert time.monotonic() < deadline
        time.sleep(0.05)
    for event in slip_events():
        publisher.publish(event)
    log_path = processes["data_dir"] / "slip_events.jsonl"
    deadline = time.monotonic() + 20
    while len(SlipLog.read(log_path)[0]) < N_EVENTS:
        assert time.monotonic() < deadline, "events not logged"
        time.sleep(0.05)

    coulomb = call_service(ros_node, PlanTransport, "/plan_transport", paper_request("coulomb"))
    assert coulomb.success
    refused = train(ros_node, name="glass", material="glass", mu_s=0.17)
    assert not refused.success and "at least 5" in refused.message

    trained = train(ros_node)
    assert trained.success, trained.message
    assert trained.model.version == 1 and trained.model.num_training_samples == N_EVENTS
    assert max(trained.model.alphas) <= 1.1 and min(trained.model.alphas) < 0.9
    processes["planner"].wait_for_line("friction model 'pla' v1", timeout=20)
    learned = call_service(ros_node, PlanTransport, "/plan_transport", paper_request("learned"))
    assert learned.success, learned.message
    assert learned.duration > coulomb.duration
    assert not np.allclose(learned.trajectory.points[5].positions, coulomb.trajectory.points[5].positions)
    # A refused training leaves the model in force.
    assert not train(ros_node, mu_s=float("nan")).success
    again = call_service(ros_node, PlanTransport, "/plan_transport", paper_request("learned"))
    assert again.duration == pytest.approx(learned.duration)


def test_kill_9_loses_no_logged_event_and_the_model_comes_back(ros_node, processes):
    log_path = processes["data_dir"] / "slip_events.jsonl"
    before = len(SlipLog.read(log_path)[0])
    processes["trainer"].process.send_signal(signal.SIGKILL)
    processes["trainer"].process.wait(timeout=10)
    assert len(SlipLog.read(log_path)[0]) == before
    restarted = start_trainer(processes["data_dir"])
    processes["trainer"] = restarted
    line = restarted.wait_for_line("trainer up", timeout=30)
    assert f"{before} slip events" in line and "1 saved models republished" in line
    # A killed server stays discovered until its DDS lease runs out, and a request sent before
    # the new one is matched is lost: a client retries, as any client of a restarted node must.
    deadline = time.monotonic() + 60
    while True:
        try:
            request = TrainFrictionModel.Request(name="pla", material="PLA", mu_s=0.21)
            second = call_service(ros_node, TrainFrictionModel, "/train_friction_model", request, timeout=10)
            break
        except AssertionError:
            assert time.monotonic() < deadline, "the restarted trainer never answered"
    # The versions go on from the saved ones. A retried request whose answer was lost (the client
    # not yet matched to the new server's replies) was still trained: each try is a version of its own.
    assert second.success and second.model.version >= 2
    saved = sorted(int(p.stem.rsplit("_v", 1)[1]) for p in (processes["data_dir"] / "models").glob("pla_v*.pt"))
    assert saved == list(range(1, second.model.version + 1))
    # The publisher of the first test is still up and sends its history to the restarted trainer,
    # which has logged all of it: none of it is logged again, whenever it arrives.
    assert second.model.num_training_samples == before == len(SlipLog.read(log_path)[0])
