"""trainer_node's online refresh over DDS, with the planner in its own process: a model trained on request
from collection slips is retrained from the cell's own faster slips (background "motion") once
refresh_after_events of them are logged; the new version is no more than those slips allow where they were
heard, the planner plans with it, and the log keeps the two origins apart."""

import contextlib
import json

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from tray_transport_interfaces.msg import FrictionModel as FrictionModelMsg
from tray_transport_interfaces.msg import SlipEvent
from tray_transport_interfaces.srv import PlanTransport, TrainFrictionModel

from helpers.polling import wait_until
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


@contextlib.contextmanager
def running_cell(ros_node, data_dir, *trainer_parameters, planner=True):
    """The trainer (config/trainer.yaml, then `trainer_parameters`: 'name:=value') and, with `planner`, the
    planner reading its models; Topics of friction_model and /diagnostics; a slip_events publisher matched."""
    processes = {}
    if planner:
        processes["planner"] = NodeProcess.module(
            "tray_transport.ros.planner_node",
            "--ros-args",
            "--params-file",
            str(CONFIG_DIR / "planner.yaml"),
            "-p",
            f"models_dir:={data_dir / 'models'}",
        )
    arguments = [f"data_dir:={data_dir}", "epochs:=800", "report_period:=0.5", *trainer_parameters]
    processes["trainer"] = NodeProcess.module(
        "tray_transport.ros.trainer_node",
        "--ros-args",
        "--params-file",
        str(CONFIG_DIR / "trainer.yaml"),
        *[part for argument in arguments for part in ("-p", argument)],
    )
    latched = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    models = Topic(ros_node, FrictionModelMsg, "friction_model", latched)
    diagnostics = Topic(ros_node, DiagnosticArray, "/diagnostics", QoSProfile(depth=100))
    publisher = ros_node.create_publisher(SlipEvent, SLIP_EVENTS_TOPIC, slip_events_publisher_qos())
    try:
        if planner:
            processes["planner"].wait_for_line("serving /plan_transport", timeout=60)
        processes["trainer"].wait_for_line("trainer up", timeout=60)
        wait_until(lambda: publisher.get_subscription_count() > 0, 30, "the trainer does not subscribe /slip_events")
        yield {**processes, "models": models, "diagnostics": diagnostics, "pub": publisher}
    finally:
        ros_node.destroy_publisher(publisher)
        models.close()
        diagnostics.close()
        assert processes["trainer"].stop() == 0
        if planner:
            processes["planner"].stop()


def collect_and_train(ros_node, cell, log_path):
    """The collection's slips (no background named, which reads as rehearsed) logged, and model 'pla' v1."""
    for event in slip_events():
        cell["pub"].publish(event)
    wait_until(lambda: len(SlipLog.read(log_path)[0]) == N_EVENTS, 60, "the collection events were not logged")
    request = TrainFrictionModel.Request(name="pla", material="PLA", mu_s=0.21)
    first = call_service(ros_node, TrainFrictionModel, "train_friction_model", request, timeout=120)
    assert first.success and first.model.version == 1, first.message
    return first.model


def test_operation_slips_refresh_the_model_the_planner_then_plans_with(ros_node, tmp_path):
    with running_cell(ros_node, tmp_path, "online_refresh:=true", f"refresh_after_events:={REFRESH_AFTER}") as cell:
        check_a_refresh(ros_node, cell, tmp_path)


def check_a_refresh(ros_node, cell, tmp_path):
    log_path = tmp_path / "slip_events.jsonl"
    first = collect_and_train(ros_node, cell, log_path)
    v1 = SampledFrictionScale(first.speeds, first.alphas)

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
        lambda: any(
            counters(s).get("online_refreshes") == "1" and counters(s).get("refreshing") == "False"
            for s in statuses(diagnostics, "trainer")
        ),
        30,
        "the refresh is not counted on /diagnostics as done",
    )
    assert all(counters(s).get("refreshes_refused") == "0" for s in statuses(diagnostics, "trainer"))


def test_the_refresh_is_off_by_default_settable_at_run_time_and_refuses_a_model_above_new_slips(ros_node, tmp_path):
    """Three slips of the cell's transports 0.15 below the collection's at 0.45-0.55 m/s: logged while the
    refresh is off (config/trainer.yaml), nothing is retrained. Switched on at run time, 'pla' is due
    already (3 new events) and its refresh starts without another event; the candidate, fitted to 33
    events of which 3 say less, stays above those three (the safe fit takes them for scatter): refused,
    counted on /diagnostics with the reason, v1 stays."""
    log_path = tmp_path / "slip_events.jsonl"
    with running_cell(ros_node, tmp_path, "refresh_after_events:=3", planner=False) as cell:
        collect_and_train(ros_node, cell, log_path)
        rng = np.random.default_rng(12)
        for i in range(3):
            speed = float(rng.uniform(0.45, 0.55))
            alpha = float(VibrationModel().alpha_true(speed, 0.21)) - 0.15
            event = SlipEvent(object_name="cube", material="PLA", mu_s=0.21, speed=speed, score=5.0, alpha=alpha)
            event.acceleration, event.background = alpha * 0.21 * 9.81, "motion"
            event.header.stamp.sec = 700 + i
            cell["pub"].publish(event)
        diagnostics = cell["diagnostics"]
        trainer_statuses = lambda: statuses(diagnostics, "trainer")  # noqa: E731
        wait_until(
            lambda: sum(counters(s)["events_in_log"] == str(N_EVENTS + 3) for s in trainer_statuses()) >= 3,
            60,
            "the slips of the transports were not logged",
        )
        assert all(
            counters(s)["online_refreshes"] == counters(s)["refreshes_refused"] == "0" for s in trainer_statuses()
        )
        assert not any("online refresh" in line for line in cell["trainer"].lines)

        switched = set_parameter(ros_node, "trainer", "online_refresh", True)
        assert switched.successful, switched.reason
        refused = lambda: [s for s in trainer_statuses() if counters(s)["refreshes_refused"] == "1"]  # noqa: E731
        wait_until(refused, 120, "the refresh was not refused")
        assert any(s.level == DiagnosticStatus.WARN and "less conservative" in s.message for s in trainer_statuses())
        assert "new slips lie more than 0.02 below" in counters(refused()[-1])["last_refresh"]
        cell["trainer"].wait_for_line("the previous model stays in force", timeout=10)
        assert counters(refused()[-1])["online_refreshes"] == "0"
        assert sorted(p.name for p in (tmp_path / "models").iterdir()) == ["pla_v1.pt"]
        assert [m.version for m in cell["models"].messages if m.name == "pla"] == [1]


def set_parameter(node, target, name, value):
    request = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
    (result,) = call_service(node, SetParameters, f"{target}/set_parameters", request).results
    return result
