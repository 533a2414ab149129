"""Run-time parameter changes of the planner and the trainer, over DDS, as `ros2 param set` makes them:
what the issue asks to be settable (max_planning_time, the limits' scale, the default friction model)
is, checked against its range and type, and takes effect on the next request; what is read-only says
why. The nodes run under a namespace, their parameter services addressed by relative names.
"""

import math

import numpy as np
import pytest
from rcl_interfaces.srv import DescribeParameters, SetParameters
from rclpy.parameter import Parameter
from tray_transport_interfaces.srv import PlanTransport, TrainFrictionModel

from helpers.ros import NodeProcess
from ros.test_planner_node import paper_request
from tray_transport.resources import CONFIG_DIR
from tray_transport.ros.driver_client import call_service, get_node_parameter

NAMESPACE = "/param_cell"
PLANNER, TRAINER = f"{NAMESPACE}/planner", f"{NAMESPACE}/trainer"
PLAN_TIMEOUT = 120.0  # s: a plan on a loaded machine


@pytest.fixture(scope="module")
def planner():
    process = NodeProcess.module(
        "tray_transport.ros.planner_node",
        "--ros-args",
        "-r",
        f"__ns:={NAMESPACE}",
        "--params-file",
        str(CONFIG_DIR / "planner.yaml"),
    )
    process.wait_for_line(f"serving {NAMESPACE}/plan_transport", timeout=60)
    yield process
    assert process.stop() == 0


def set_parameter(node, target: str, name: str, value):
    request = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
    (result,) = call_service(node, SetParameters, f"{target}/set_parameters", request).results
    return result


def plan(node, request) -> PlanTransport.Response:
    return call_service(node, PlanTransport, f"{NAMESPACE}/plan_transport", request, timeout=PLAN_TIMEOUT)


def test_max_planning_time_is_settable_in_its_range_and_caps_the_next_requests(ros_node, planner):
    asked_for_more = paper_request(max_planning_time=1e6)
    assert "clamped to this node's 10 s" in plan(ros_node, asked_for_more).message
    assert set_parameter(ros_node, PLANNER, "max_planning_time", 2.5).successful
    try:
        for refused_value in (-1.0, 0.0, 1e5, math.nan, 3):  # out of [0.001, 3600], not finite, an integer
            result = set_parameter(ros_node, PLANNER, "max_planning_time", refused_value)
            assert not result.successful and result.reason, refused_value
        assert get_node_parameter(ros_node, PLANNER, "max_planning_time") == 2.5
        answer = plan(ros_node, asked_for_more)
        assert answer.success and "clamped to this node's 2.5 s" in answer.message, answer.message
    finally:
        assert set_parameter(ros_node, PLANNER, "max_planning_time", 10.0).successful


def test_the_velocity_limits_scale_bounds_the_next_plans_velocities(ros_node, planner):
    limit = math.pi  # rad/s, every UR5e joint (config/ur5e.yaml)
    fast = plan(ros_node, paper_request())
    assert fast.success, fast.message
    peak = max(abs(v) for point in fast.trajectory.points for v in point.velocities)
    assert peak > 0.3 * limit, "the scale below would not bind"
    assert set_parameter(ros_node, PLANNER, "velocity_scale", 0.25).successful
    try:
        assert not set_parameter(ros_node, PLANNER, "velocity_scale", 1.5).successful  # above the URDF limits
        slow = plan(ros_node, paper_request())
        assert slow.success, slow.message
        velocities = np.array([point.velocities for point in slow.trajectory.points])
        assert np.abs(velocities).max() <= 0.25 * limit
        # The slowest a joint may go: its distance at 0.25 pi rad/s bounds the duration from below.
        positions = np.array([point.positions for point in slow.trajectory.points])
        travel = np.abs(positions[-1] - positions[0]).max()
        assert slow.duration >= travel / (0.25 * limit) > fast.duration
    finally:
        assert set_parameter(ros_node, PLANNER, "velocity_scale", 1.0).successful


def test_a_request_that_names_no_friction_model_gets_the_default(ros_node, planner):
    coulomb = plan(ros_node, paper_request("coulomb"))
    assert coulomb.success, coulomb.message
    unnamed = plan(ros_node, paper_request(""))
    assert unnamed.success, unnamed.message
    assert unnamed.duration == pytest.approx(coulomb.duration, abs=1e-9)  # the same plan: the default is coulomb
    refused = set_parameter(ros_node, PLANNER, "default_friction_model", "none")
    assert not refused.successful and "planned with friction" in refused.reason
    assert set_parameter(ros_node, PLANNER, "default_friction_model", "learned_glass").successful
    try:
        answer = plan(ros_node, paper_request(""))
        assert not answer.success and "unknown friction_model 'learned_glass'" in answer.message, answer.message
    finally:
        assert set_parameter(ros_node, PLANNER, "default_friction_model", "coulomb").successful


def test_a_read_only_setting_is_refused_and_says_why(ros_node, planner):
    refused = set_parameter(ros_node, PLANNER, "check_rate", 100.0)
    assert not refused.successful and "read-only" in refused.reason
    (descriptor,) = call_service(
        ros_node, DescribeParameters, f"{PLANNER}/describe_parameters", DescribeParameters.Request(names=["check_rate"])
    ).descriptors
    assert descriptor.read_only and "read-only: unsafe" in descriptor.additional_constraints
    assert get_node_parameter(ros_node, PLANNER, "check_rate") == 500.0


@pytest.fixture(scope="module")
def trainer(tmp_path_factory):
    process = NodeProcess.module(
        "tray_transport.ros.trainer_node",
        "--ros-args",
        "-r",
        f"__ns:={NAMESPACE}",
        "-p",
        f"data_dir:={tmp_path_factory.mktemp('trainer')}",
    )
    process.wait_for_line("trainer up", timeout=60)
    yield process
    assert process.stop() == 0


def test_the_trainers_min_samples_is_settable_and_used_by_the_next_request(ros_node, trainer):
    request = TrainFrictionModel.Request(name="m", material="PLA", mu_s=0.21)

    def train():
        return call_service(ros_node, TrainFrictionModel, f"{NAMESPACE}/train_friction_model", request, timeout=60)

    assert "at least 5 are needed" in train().message  # an empty log
    assert set_parameter(ros_node, TRAINER, "min_samples", 7).successful
    assert "at least 7 are needed" in train().message
    assert not set_parameter(ros_node, TRAINER, "min_samples", 1).successful  # a curve needs two points
    assert not set_parameter(ros_node, TRAINER, "data_dir", "/tmp").successful  # read-only: the log is open
