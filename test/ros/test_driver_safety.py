"""The mock driver refuses what it can tell is unsafe, whoever sends it: joint limits, absurd
durations, and (reject_friction_violations, read-only: set at start-up) motions that would
slide an object it holds on its simulated tray."""

import math
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from tray_transport_interfaces.msg import SlipEvent
from tray_transport_interfaces.srv import SetObjects

from helpers.ros import NodeProcess
from ros.test_bad_input_properties import floats, names
from ros.test_mock_workcell_node import call, cube_msg
from tray_transport.model.description import UR_JOINT_NAMES
from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import TrayRobot, level_tray_pose
from tray_transport.model.trajectory import minimum_jerk
from tray_transport.physics.friction import FrictionModel
from tray_transport.planning import TransportPlanner, TransportProblem
from tray_transport.ros.conversions import seconds_to_duration, trajectory_to_msg
from tray_transport.ros.driver_client import DriverClient, get_node_parameter, wait_until

ROBOT = TrayRobot()
CUBE = TransportedObject("cube", (0.0, 0.0, 0.025), 0.21)


@pytest.fixture(scope="module")
def driver():
    process = NodeProcess.module("tray_transport.ros.mock_ur5e_driver_node")
    process.wait_for_line("friction check on", timeout=30)
    yield process
    assert process.stop() == 0


@pytest.fixture(scope="module")
def client(driver, ros_node):
    client = DriverClient(ros_node)
    client.wait_for_joint_state(timeout=30)
    assert call(ros_node, SetObjects, "/mock/set_objects", SetObjects.Request(objects=[cube_msg()])).success
    return client


@pytest.fixture(scope="module")
def onsets(ros_node):
    heard = []
    ros_node.create_subscription(
        SlipEvent, "/mock/slip_onsets", heard.append, QoSProfile(depth=20, reliability=ReliabilityPolicy.RELIABLE)
    )
    return heard


def plan_to(q_start, goal, friction):
    q_goal = ROBOT.ik_tray_nearest(level_tray_pose(goal), seed=q_start)
    result = TransportPlanner(ROBOT).plan(TransportProblem(q_start, q_goal, [CUBE], friction))
    assert result.success, result.message
    return result


def send_and_wait(client, trajectory):
    start_ns = client.send(trajectory, start_in=1.0)  # late, it would be refused as a jump
    wait_until(client.node, start_ns + int((trajectory.duration + 0.3) * 1e9))


def set_friction_check(node, on: bool):
    """The driver's answer (SetParametersResult) to a run-time change of reject_friction_violations."""
    request = SetParameters.Request(parameters=[Parameter("reject_friction_violations", value=on).to_parameter_msg()])
    return call(node, SetParameters, "/mock_ur5e_driver/set_parameters", request).results[0]


def test_a_motion_that_slides_the_cube_is_refused_and_a_planned_one_runs(driver, client, onsets):
    q0 = client.record.latest()[1]
    sliding = plan_to(q0, (0.15, 0.80, 0.20), None)  # no friction constraint: the cube slides
    seen = len(driver.lines)
    send_and_wait(client, sliding.trajectory(ROBOT.joint_names))
    line = driver.wait_for_line("trajectory rejected", after=seen)
    assert "friction cone broken: object 'cube'" in line and "reject_friction_violations" in line
    np.testing.assert_allclose(client.record.latest()[1], q0, atol=0)

    safe = plan_to(q0, (0.15, 0.80, 0.20), FrictionModel.coulomb())
    seen = len(driver.lines)
    send_and_wait(client, safe.trajectory(ROBOT.joint_names))
    driver.wait_for_line("executing a trajectory", after=seen)
    # Executed (the simulated vibration may still make it slip: the check is the Coulomb cone).
    np.testing.assert_allclose(client.record.latest()[1], safe.trajectory(ROBOT.joint_names).positions[-1], atol=1e-9)


def test_no_node_can_switch_the_check_off_at_run_time(ros_node, driver, client, onsets):
    q0 = client.record.latest()[1]
    sliding = plan_to(q0, (0.75, 0.30, 0.20), None)  # back from where the first test left the arm
    assert call(ros_node, SetObjects, "/mock/set_objects", SetObjects.Request(objects=[cube_msg()])).success
    seen = len(driver.lines)
    answer = set_friction_check(ros_node, False)
    assert not answer.successful and "read-only" in answer.reason
    warning = driver.wait_for_line("refused a run-time change of reject_friction_violations", after=seen)
    assert "WARN" in warning
    assert get_node_parameter(ros_node, "mock_ur5e_driver", "reject_friction_violations") is True
    slips = len(onsets)
    send_and_wait(client, sliding.trajectory(ROBOT.joint_names))
    assert "friction cone broken: object 'cube'" in driver.wait_for_line("trajectory rejected", after=seen)
    np.testing.assert_allclose(client.record.latest()[1], q0, atol=0)
    time.sleep(0.2)
    assert len(onsets) == slips, "the motion was refused: the cube cannot have slid"


def test_an_absurd_duration_is_refused(driver, client):
    q0 = client.record.latest()[1]
    msg = trajectory_to_msg(minimum_jerk(UR_JOINT_NAMES, q0, q0, 1e6, 2))  # sampled at 500 Hz: 5e8 states
    seen = len(driver.lines)
    client.publish(msg)
    assert "at most 600 s" in driver.wait_for_line("trajectory rejected", after=seen)
    assert driver.alive


@settings(max_examples=40, deadline=None, derandomize=True)
@given(
    joint_names=names,
    points=st.lists(
        st.tuples(st.lists(floats, max_size=7), st.lists(floats, max_size=7), st.floats(0.0, 1e7)), max_size=4
    ),
)
def test_any_trajectory_message_leaves_the_driver_running(driver, client, joint_names, points):
    msg = JointTrajectory(joint_names=joint_names)
    for positions, velocities, t in points:
        msg.points.append(
            JointTrajectoryPoint(positions=positions, velocities=velocities, time_from_start=seconds_to_duration(t))
        )
    client.publish(msg)
    assert driver.alive


def test_a_valid_trajectory_still_runs_after_the_bad_ones(driver, client):
    time.sleep(0.5)
    assert driver.alive
    q0 = client.record.latest()[1]
    seen = len(driver.lines)
    send_and_wait(client, minimum_jerk(UR_JOINT_NAMES, q0, q0 + 0.02, 0.4, 4))
    driver.wait_for_line("executing a trajectory", after=seen)
    assert not math.isclose(client.record.latest()[1][0], q0[0])
