"""A mock driver started with reject_friction_violations false (data collection, the demo) says so
at start-up, executes motions that slide objects, and cannot be switched back at run time either:
the switch is read-only both ways."""

import time

import pytest
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from tray_transport_interfaces.msg import SlipEvent
from tray_transport_interfaces.srv import SetObjects

from helpers.ros import NodeProcess
from ros.test_driver_safety import plan_to, send_and_wait
from ros.test_mock_workcell_node import call, cube_msg
from tray_transport.model.robot import TrayRobot
from tray_transport.ros.driver_client import DriverClient, get_node_parameter

ROBOT = TrayRobot()


@pytest.fixture(scope="module")
def driver():
    process = NodeProcess.module(
        "tray_transport.ros.mock_ur5e_driver_node", "--ros-args", "-p", "reject_friction_violations:=false"
    )
    process.wait_for_line("mock ur5e driver up", timeout=60)
    yield process
    assert process.stop() == 0


def test_the_driver_warns_at_start_up_and_refuses_a_run_time_change(driver, ros_node):
    assert "WARN" in driver.wait_for_line("friction check OFF", timeout=10)
    seen = len(driver.lines)
    request = SetParameters.Request(parameters=[Parameter("reject_friction_violations", value=True).to_parameter_msg()])
    answer = call(ros_node, SetParameters, "/mock_ur5e_driver/set_parameters", request).results[0]
    assert not answer.successful and "read-only" in answer.reason
    assert "WARN" in driver.wait_for_line("refused a run-time change of reject_friction_violations to True", after=seen)
    assert get_node_parameter(ros_node, "mock_ur5e_driver", "reject_friction_violations") is False


def test_a_motion_that_slides_the_cube_is_executed(driver, ros_node):
    onsets = []
    ros_node.create_subscription(
        SlipEvent, "/mock/slip_onsets", onsets.append, QoSProfile(depth=20, reliability=ReliabilityPolicy.RELIABLE)
    )
    client = DriverClient(ros_node)
    q0 = client.wait_for_joint_state(timeout=30)
    sliding = plan_to(q0, (0.15, 0.80, 0.20), None)  # no friction constraint: the cube slides
    assert call(ros_node, SetObjects, "/mock/set_objects", SetObjects.Request(objects=[cube_msg()])).success
    seen = len(driver.lines)
    send_and_wait(client, sliding.trajectory(ROBOT.joint_names))
    driver.wait_for_line("executing a trajectory", after=seen)
    time.sleep(0.2)
    assert onsets, "the sliding motion ran: the cube must have slid"
