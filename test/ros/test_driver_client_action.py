"""DriverClient through the controller's FollowJointTrajectory (as the demo and the collector use it):
a move the driver refuses raises ExecutionRefused instead of passing unnoticed, and the arm stays; a
move it accepts ends at its target; resent (goal_attempts), an unsafe move is refused at every attempt."""

import time

import numpy as np
import pytest

from helpers.ros import NodeProcess
from tray_transport.ros.driver_client import DriverClient, ExecutionRefused
from tray_transport.ros.transport_client import FOLLOW_JOINT_TRAJECTORY


@pytest.fixture(scope="module")
def driver():
    process = NodeProcess.module(
        "tray_transport.ros.mock_ur5e_driver_node", "--ros-args", "-p", "simulate_workcell:=false"
    )
    process.wait_for_line("mock ur5e driver up", timeout=60)
    yield process
    assert process.stop() == 0


def test_a_refused_move_raises_and_an_accepted_one_arrives(driver, ros_node):
    client = DriverClient(ros_node, follow_joint_trajectory=FOLLOW_JOINT_TRAJECTORY)
    q0 = client.wait_for_joint_state(timeout=60)
    target = q0 + np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    # 1 rad in 0.1 s: ~19 rad/s peak, six times the base joint's limit.
    with pytest.raises(ExecutionRefused, match="rejected"):
        client.move_to(target, peak_speed=100.0, duration=0.1, start_in=0.5)
    np.testing.assert_allclose(client.wait_for_joint_state(), q0, atol=1e-12)
    client.move_to(target, peak_speed=1.0, start_in=0.5)
    np.testing.assert_allclose(client.wait_for_joint_state(), target, atol=1e-9)
    line = driver.wait_for_line(r"goal rejected \(INVALID_GOAL\): .*velocity", timeout=30)
    assert "shoulder_pan_joint" in line


def test_an_unsafe_trajectory_is_refused_at_every_attempt_and_the_arm_stays(driver, ros_node):
    client = DriverClient(ros_node, follow_joint_trajectory=FOLLOW_JOINT_TRAJECTORY, goal_attempts=3)
    q0 = client.wait_for_joint_state(timeout=60)
    seen = len(driver.lines)
    # 1 rad in 0.1 s: ~19 rad/s peak, six times the base joint's limit, however late it starts.
    with pytest.raises(ExecutionRefused, match="3 time"):
        client.move_to(q0 + np.array([1.0, 0, 0, 0, 0, 0]), peak_speed=100.0, duration=0.1, start_in=0.5)
    np.testing.assert_allclose(client.wait_for_joint_state(), q0, atol=1e-12)
    deadline = time.monotonic() + 30
    while sum("goal rejected" in line for line in driver.lines[seen:]) < 3 and time.monotonic() < deadline:
        time.sleep(0.05)
    rejections = [line for line in driver.lines[seen:] if "goal rejected" in line]
    assert len(rejections) == 3 and all("velocity" in line for line in rejections), rejections
