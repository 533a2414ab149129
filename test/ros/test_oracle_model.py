"""The oracle over DDS: the mock driver publishes its own friction law as the model 'sim_truth'
(latched), which the trainer refuses to train under."""

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from tray_transport_interfaces.msg import FrictionModel as FrictionModelMsg
from tray_transport_interfaces.srv import TrainFrictionModel

from helpers.ros import NodeProcess, Topic
from ros.test_trainer_node import call_service
from tray_transport.physics.friction import SIM_TRUTH_NAME, SampledFrictionScale

LATCHED = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


@pytest.fixture(scope="module")
def driver():
    process = NodeProcess.module(
        "tray_transport.ros.mock_ur5e_driver_node", "--ros-args", "-p", "vibration_normal_gain:=0.2"
    )
    process.wait_for_line("mock ur5e driver up", timeout=60)
    yield process
    assert process.stop() == 0, "the driver did not exit cleanly on SIGINT"


def test_the_mock_publishes_its_own_law_latched_for_a_late_subscriber(driver, ros_node):
    topic = Topic(ros_node, FrictionModelMsg, "friction_model", LATCHED)  # joins after the driver published
    try:
        topic.wait_for(lambda: any(m.name == SIM_TRUTH_NAME for m in topic.messages), timeout=60)
        msg = next(m for m in topic.messages if m.name == SIM_TRUTH_NAME)
    finally:
        topic.close()
    assert not msg.weights_path
    alpha = SampledFrictionScale(msg.speeds, msg.alphas)  # the planner's own check of a sampled curve
    speeds = np.linspace(0.0, 2.5, 251)
    law = 1.0 - 0.2 * speeds**1.5  # the driver's vibration_normal_gain 0.2, exponent 1.5, one tone
    above_floor = law > 0.1
    np.testing.assert_allclose(alpha(speeds)[0][above_floor], law[above_floor], atol=1e-4)
    assert np.all(alpha(speeds)[0] > 0.0) and np.all(np.diff(alpha(speeds)[0]) <= 1e-12)


def test_the_trainer_refuses_to_train_under_the_oracles_name(ros_node, tmp_path):
    trainer = NodeProcess.module("tray_transport.ros.trainer_node", "--ros-args", "-p", f"data_dir:={tmp_path}")
    try:
        trainer.wait_for_line("trainer up", timeout=60)
        request = TrainFrictionModel.Request(name=SIM_TRUTH_NAME, material="PLA", mu_s=0.21)
        answer = call_service(ros_node, TrainFrictionModel, "train_friction_model", request)
        assert not answer.success and "reserved" in answer.message
        assert not list((tmp_path / "models").glob("*"))
    finally:
        assert trainer.stop() == 0
