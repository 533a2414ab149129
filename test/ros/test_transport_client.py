"""TransportClient and FollowJointTrajectoryClient over DDS, against the mock driver, the planner and the executor.

plan() answers as the planner does; execute() runs a plan through FollowJointTrajectory to its end
(the arm at the plan's last point), a rejected trajectory is seen as rejected; cancel_task() stops
an execution (CANCELED, the arm at rest short of the goal); the blocking client raises
ExecutionRefused for a rejected trajectory and reports success for one the arm ran.
"""

import time

import numpy as np
import pytest

from ros.test_transport_executor import GOAL, START, cell, tray_position  # noqa: F401 - fixture
from tray_transport.model.description import UR_JOINT_NAMES
from tray_transport.model.objects import TransportedObject
from tray_transport.model.trajectory import minimum_jerk
from tray_transport.ros.conversions import nanoseconds_to_time, trajectory_from_msg, trajectory_to_msg
from tray_transport.ros.driver_client import DriverClient
from tray_transport.ros.transport_client import (
    ExecutionRefused,
    FollowJointTrajectoryClient,
    TaskResult,
    TransportClient,
)

DEADLINE = 120.0


def cube_object() -> TransportedObject:
    return TransportedObject(name="cube", centroid=(0.0, 0.0, 0.025), mu_s=0.21, mass=0.05, material="PLA")


@pytest.fixture(scope="module")
def driver(cell, ros_node):  # noqa: F811
    client = DriverClient(ros_node)
    client.wait_for_joint_state(timeout=60)
    return client


@pytest.fixture(scope="module")
def client(cell):  # noqa: F811
    with TransportClient() as client:
        yield client


def at_rest(driver, settle=0.3):
    """Wait until the states received cover `settle` s of an arm at rest (the test's node may lag the driver)."""
    deadline = time.monotonic() + DEADLINE
    while time.monotonic() < deadline:
        latest_ns = driver.record.latest()[0]
        stamps, _, velocities = driver.record.between(latest_ns - int(settle * 1e9), latest_ns)
        if len(stamps) > 10 and not np.any(velocities):
            return
        time.sleep(0.05)
    pytest.fail("the arm did not come to rest")


def wait_complete(client):
    deadline = time.monotonic() + DEADLINE
    while not client.is_task_complete():
        assert time.monotonic() < deadline, "the task did not complete"
    return client.get_result()


def test_plan_then_execute_runs_the_plan_to_its_end(client, driver):
    here = tray_position(driver)
    target = GOAL if np.linalg.norm(here - np.array(START)) < 1e-2 else START
    plan = client.plan(goal=target, start=tuple(here), objects=[cube_object()], duration=1.5)
    assert plan.success, plan.message
    assert client.execute(plan, start_in=2.0)
    assert wait_complete(client) is TaskResult.SUCCEEDED
    assert client.result.error_code == 0
    at_rest(driver)
    np.testing.assert_allclose(driver.wait_for_joint_state(), trajectory_from_msg(plan.trajectory).positions[-1])


def test_a_rejected_execution_is_reported_and_cancel_stops_a_running_one(client, driver):
    q0 = driver.wait_for_joint_state()
    too_fast = minimum_jerk(UR_JOINT_NAMES, q0, q0 + [3.0, 0, 0, 0, 0, 0], 0.5)
    assert not client.execute(too_fast)
    assert client.is_task_complete() and client.get_result() is TaskResult.UNKNOWN

    slow = minimum_jerk(UR_JOINT_NAMES, q0, q0 + [0.8, 0, 0, 0, 0, 0.8], 3.0)
    assert client.execute(slow, start_in=2.0)
    time.sleep(3.3)
    assert client.get_feedback() is not None
    client.cancel_task()
    assert wait_complete(client) is TaskResult.CANCELED
    at_rest(driver)
    moved = np.abs(driver.wait_for_joint_state() - q0)[[0, 5]]
    assert np.all(moved > 0.05) and np.all(moved < 0.75), moved


def test_the_blocking_client_raises_for_a_rejected_trajectory(driver):
    blocking = FollowJointTrajectoryClient(driver.node)
    q0 = driver.wait_for_joint_state()
    start_ns = driver.node.get_clock().now().nanoseconds + int(2e9)  # ahead enough for a loaded machine
    too_fast = trajectory_to_msg(minimum_jerk(UR_JOINT_NAMES, q0, q0 + 3.0, 0.5), nanoseconds_to_time(start_ns))
    with pytest.raises(ExecutionRefused, match="rejected"):
        blocking.execute(too_fast)
    start_ns = driver.node.get_clock().now().nanoseconds + int(2e9)
    back = trajectory_to_msg(minimum_jerk(UR_JOINT_NAMES, q0, q0 - 0.1, 0.6), nanoseconds_to_time(start_ns))
    execution = blocking.execute(back)
    assert execution.succeeded and execution.error_code == 0
    np.testing.assert_allclose(driver.wait_for_joint_state(), q0 - 0.1, atol=1e-9)
