"""trainer_node publishes the safe alpha (issue #17): the FrictionModel's curve never lies above the
simulator's alpha_true, at the trained speeds or beyond them, falls with speed, and stays in (0, 1]."""

import time

import numpy as np
import pytest
from tray_transport_interfaces.msg import SlipEvent
from tray_transport_interfaces.srv import TrainFrictionModel

from helpers.ros import NodeProcess
from ros.test_trainer_node import N_EVENTS, call_service, slip_events
from tray_transport.learning.event_log import SlipLog
from tray_transport.physics.friction import SampledFrictionScale
from tray_transport.ros.qos import SLIP_EVENTS_TOPIC, slip_events_publisher_qos
from tray_transport.sim.tray_physics import VibrationModel


def test_the_published_model_is_below_the_truth_at_every_speed(ros_node, tmp_path):
    trainer = NodeProcess.module(
        "tray_transport.ros.trainer_node", "--ros-args", "-p", f"data_dir:={tmp_path}", "-p", "epochs:=300"
    )
    publisher = ros_node.create_publisher(SlipEvent, SLIP_EVENTS_TOPIC, slip_events_publisher_qos())
    try:
        trainer.wait_for_line("trainer up", timeout=60)
        deadline = time.monotonic() + 30
        while publisher.get_subscription_count() == 0:
            assert time.monotonic() < deadline, "the trainer does not subscribe /slip_events"
            time.sleep(0.05)
        events = list(slip_events())  # alpha_true of the mock's law + 0.01 noise, 0.15-0.9 m/s
        for event in events:
            publisher.publish(event)
        deadline = time.monotonic() + 60
        while len(SlipLog.read(tmp_path / "slip_events.jsonl")[0]) < N_EVENTS:
            assert time.monotonic() < deadline, "events not logged"
            time.sleep(0.05)
        request = TrainFrictionModel.Request(name="pla", material="PLA", mu_s=0.21)
        answer = call_service(ros_node, TrainFrictionModel, "train_friction_model", request, timeout=120)
        assert answer.success, answer.message
        alpha = SampledFrictionScale(answer.model.speeds, answer.model.alphas)
        speeds = np.linspace(0.0, 2.0, 401)
        truth = np.clip(VibrationModel().alpha_true(speeds, 0.21), 0.0, 1.0)
        values = alpha(speeds)[0]
        # 0.01 noise on the slips: within two of it, never beyond; alpha_true reaches 0 at 2 m/s, the model its floor
        assert np.all(values <= np.maximum(truth, 0.05) + 0.02)
        fastest = max(e.speed for e in events)
        assert np.all(values[speeds > fastest + 0.15] <= 0.05 + 1e-9)  # a speed limit past the slips heard
        assert np.all(np.diff(answer.model.alphas) <= 0.0) and min(answer.model.alphas) > 0.0
    finally:
        ros_node.destroy_publisher(publisher)
        assert trainer.stop() == 0


def test_a_slip_on_a_tilted_tray_is_logged_with_its_normal_and_tangential_force(ros_node, tmp_path):
    """The tray tilted by 0.2 rad about its x axis while accelerating at 3 m/s^2 along base y: the trainer
    logs s and ||t|| of f = a - g across the tilted normal (what it trains on), not ||a|| alone."""
    import math

    from sensor_msgs.msg import JointState

    from tray_transport.model.description import PAPER_START_POSITIONS
    from tray_transport.model.robot import TrayRobot, level_tray_pose

    robot = TrayRobot()
    tilt = np.eye(4)
    tilt[1:3, 1:3] = [[math.cos(0.2), -math.sin(0.2)], [math.sin(0.2), math.cos(0.2)]]
    q = robot.ik_tray_nearest(level_tray_pose((0.5, 0.4, 0.3)) @ tilt, seed=np.array(PAPER_START_POSITIONS))
    normal = robot.tray_normal(q, "base")
    acceleration = np.array([0.0, 3.0, 0.0])
    force = acceleration + np.array([0.0, 0.0, 9.81])
    expected_s = float(force @ normal)
    expected_t = float(np.linalg.norm(force - expected_s * normal))
    assert abs(expected_t - 3.0) > 0.5  # the tilt matters here
    trainer = NodeProcess.module("tray_transport.ros.trainer_node", "--ros-args", "-p", f"data_dir:={tmp_path}")
    publisher = ros_node.create_publisher(SlipEvent, SLIP_EVENTS_TOPIC, slip_events_publisher_qos())
    try:
        trainer.wait_for_line("trainer up", timeout=60)
        deadline = time.monotonic() + 30
        while publisher.get_subscription_count() == 0:
            assert time.monotonic() < deadline, "the trainer does not subscribe /slip_events"
            time.sleep(0.05)
        event = next(slip_events(1))
        event.joint_state = JointState(name=list(robot.joint_names), position=[float(x) for x in q])
        event.tray_linear_acceleration.x, event.tray_linear_acceleration.y, event.tray_linear_acceleration.z = (
            acceleration.tolist()
        )
        event.acceleration = 3.0
        publisher.publish(event)
        deadline = time.monotonic() + 60
        while not SlipLog.read(tmp_path / "slip_events.jsonl")[0]:
            assert time.monotonic() < deadline, "event not logged"
            time.sleep(0.05)
        logged = SlipLog.read(tmp_path / "slip_events.jsonl")[0][0]
        assert logged.normal_force == pytest.approx(expected_s, rel=1e-6)
        assert logged.tangential_force == pytest.approx(expected_t, rel=1e-6)
    finally:
        ros_node.destroy_publisher(publisher)
        assert trainer.stop() == 0


def test_slips_claiming_more_friction_than_coulomb_are_left_out(ros_node, tmp_path):
    """alpha_true <= alpha is all a slip proves: three slips at alpha 2.5 (heard far past the threshold)
    prove nothing and are not trained on; the other thirty are."""
    trainer = NodeProcess.module(
        "tray_transport.ros.trainer_node", "--ros-args", "-p", f"data_dir:={tmp_path}", "-p", "epochs:=300"
    )
    publisher = ros_node.create_publisher(SlipEvent, SLIP_EVENTS_TOPIC, slip_events_publisher_qos())
    try:
        trainer.wait_for_line("trainer up", timeout=60)
        deadline = time.monotonic() + 30
        while publisher.get_subscription_count() == 0:
            assert time.monotonic() < deadline, "the trainer does not subscribe /slip_events"
            time.sleep(0.05)
        events = list(slip_events(N_EVENTS + 3, seed=4))
        for vacuous in events[N_EVENTS:]:
            vacuous.acceleration, vacuous.alpha = 2.5 * 0.21 * 9.81, 2.5
        for event in events:
            publisher.publish(event)
        deadline = time.monotonic() + 60
        while len(SlipLog.read(tmp_path / "slip_events.jsonl")[0]) < N_EVENTS + 3:
            assert time.monotonic() < deadline, "events not logged"
            time.sleep(0.05)
        request = TrainFrictionModel.Request(name="pla", material="PLA", mu_s=0.21)
        answer = call_service(ros_node, TrainFrictionModel, "train_friction_model", request, timeout=120)
        assert answer.success, answer.message
        assert answer.model.num_training_samples == N_EVENTS
        assert max(answer.model.alphas) <= 1.0
    finally:
        ros_node.destroy_publisher(publisher)
        assert trainer.stop() == 0
