"""trainer_node's online refresh over DDS, with the planner in its own process: a model trained on request
from collection slips is retrained from the cell's own faster slips (background "motion") once
refresh_after_events of them are logged; the new version is no more than those slips allow where they were
heard, the planner plans with it, and the log keeps the two origins apart."""

import json
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from tray_transport_interfaces.msg import FrictionModel as FrictionModelMsg
from tray_transport_interfaces.msg import SlipEvent
from tray_transport_interfaces.srv import PlanTransport, TrainFrictionModel

from helpers.ros import NodeProcess, Topic, counters, statuses
from ros.test_planner_node import paper_request
from ros.test_trainer_node import N_EVENTS, call_service, slip_events
from tray_transport.learning.event_log import SlipLog
from tray_transport.physics.friction import SampledFrictionScale
from tray_transport.resources import CONFIG_DIR
from tray_transport.ros.qos import SLIP_EVENTS_TOPIC, slip_events_publisher_qos
from tray_transport.sim.tray_physics import VibrationModel

REFRESH_AFTER = 10
TOLERANCE = 0.02  # the refresh's: alpha a heard slip may lie below the published model


def wait_until(condition, within, what):
    deadline = time.monotonic() + within
    while not condition():
        assert time.monotonic() < deadline, what
        time.sleep(0.05)


def operation_events(n=REFRESH_AFTER, seed=11):
    """Slips of the cell's own transports, heard against the motion model: faster than the collection's
    (0.9-1.2 m/s against 0.15-0.9), so with less friction (the mock's law falls with speed), 0.005 noise."""
    rng = np.random.default_rng(seed)
    vibration = VibrationModel()
    for i in range(n):
        speed = float(rng.uniform(0.9, 1.2))
        alpha = float(vibration.alpha_true(speed, 0.21)) + 0.005 * float(rng.standard_normal())
        event = SlipEvent(object_name="cube", material="PLA", mu_s=0.21, speed=speed, score=5.0, alpha=alpha)
        event.acceleration = alpha * 0.21 * 9.81
        event.background, event.confidence = "motion", 0.8
        event.object_names, event.demand_ratios = ["cube"], [alpha]
        event.header.stamp.sec = 500 + i
        yield event


@pytest.fixture
def cell(ros_node, tmp_path):
    planner = NodeProcess.module(
        "tray_transport.ros.planner_node",
        "--ros-args",
        "--params-file",
        str(CONFIG_DIR / "planner.yaml"),
        "-p",
        f"models_dir:={tmp_path / 'models'}",
    )
    trainer = NodeProcess.module(
        "tray_transport.ros.trainer_node",
        "--ros-args",
        "--params-file",
        str(CONFIG_DIR / "trainer.yaml"),
        "-p",
        f"data_dir:={tmp_path}",
        "-p",
        "epochs:=800",
        "-p",
        "online_refresh:=true",
        "-p",
        f"refresh_after_events:={REFRESH_AFTER}",
        "-p",
        "report_period:=0.5",
    )
    latched = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    models = Topic(ros_node, FrictionModelMsg, "friction_model", latched)
    diagnostics = Topic(ros_node, DiagnosticArray, "/diagnostics", QoSProfile(depth=100))
    publisher = ros_node.create_publisher(SlipEvent, SLIP_EVENTS_TOPIC, slip_events_publisher_qos())
    try:
        planner.wait_for_line("serving /plan_transport", timeout=60)
        trainer.wait_for_line("trainer up", timeout=60)
        wait_until(lambda: publisher.get_subscription_count() > 0, 30, "the trainer does not subscribe /slip_events")
        yield {"planner": planner, "trainer": trainer, "models": models, "diagnostics": diagnostics, "pub": publisher}
    finally:
        ros_node.destroy_publisher(publisher)
        models.close()
        diagnostics.close()
        assert trainer.stop() == 0
        planner.stop()


def test_operation_slips_refresh_the_model_the_planner_then_plans_with(ros_node, cell, tmp_path):
    log_path = tmp_path / "slip_events.jsonl"
    for event in slip_events():  # collection: no background named, which reads as rehearsed
        cell["pub"].publish(event)
    wait_until(lambda: len(SlipLog.read(log_path)[0]) == N_EVENTS, 60, "the collection events were not logged")
    request = TrainFrictionModel.Request(name="pla", material="PLA", mu_s=0.21)
    first = call_service(ros_node, TrainFrictionModel, "train_friction_model", request, timeout=120)
    assert first.success and first.model.version == 1, first.message
    v1 = SampledFrictionScale(first.model.speeds, first.model.alphas)

    operation = list(operation_events())
    for event in operation:
        cell["pub"].publish(event)
    models = cell["models"]
    refreshed = lambda: [m for m in models.messages if m.name == "pla" and m.version == 2]  # noqa: E731
    models.wait_for(lambda: refreshed(), timeout=180, about=lambda: cell["trainer"].lines[-5:])
    v2 = refreshed()[0]
    assert v2.num_training_samples == N_EVENTS + REFRESH_AFTER and v2.material == "PLA" and v2.mu_s == 0.21
    line = cell["trainer"].wait_for_line("model 'pla' v2: online refresh of v1", timeout=10)
    assert f"{N_EVENTS + REFRESH_AFTER} events ({REFRESH_AFTER} operation, {N_EVENTS} collection)" in line
    speeds = np.array([e.speed for e in operation])
    alphas = np.array([e.alpha for e in operation])
    alpha_v2 = SampledFrictionScale(v2.speeds, v2.alphas)(speeds)[0]
    assert np.all(alpha_v2 <= alphas + TOLERANCE), "the refreshed model claims more friction than slips heard"
    # v1 knew nothing past 0.9 m/s and fell to its floor there; v2 has learned the faster slips.
    assert np.all(v1(speeds[speeds > 1.05])[0] <= 0.05 + 1e-9)
    assert np.max(alpha_v2) > 0.2
    assert np.all(np.diff(v2.alphas) <= 0.0) and min(v2.alphas) > 0.0

    cell["planner"].wait_for_line("friction model 'pla' v2", timeout=30)
    plan = call_service(ros_node, PlanTransport, "/plan_transport", paper_request("learned"), timeout=120)
    assert plan.success, plan.message
    assert (plan.friction_model_name, plan.friction_model_version) == ("pla", 2)

    # The log keeps the origins apart: the background each event was heard against, and its confidence.
    lines = [json.loads(line) for line in log_path.read_text().splitlines()]
    assert [line["background"] for line in lines] == ["rehearsed"] * N_EVENTS + ["motion"] * REFRESH_AFTER
    assert [line["confidence"] for line in lines[N_EVENTS:]] == [0.8] * REFRESH_AFTER
    assert len(list((tmp_path / "models").glob("pla_v*.pt"))) == 2

    diagnostics = cell["diagnostics"]
    wait_until(
        lambda: any(counters(s).get("online_refreshes") == "1" for s in statuses(diagnostics, "trainer")),
        30,
        "the refresh is not counted on /diagnostics",
    )
    assert all(counters(s).get("refreshes_refused") == "0" for s in statuses(diagnostics, "trainer"))
