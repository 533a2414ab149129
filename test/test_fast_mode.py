"""Fast mode: the mock driver on simulated time (/clock), faster than real time."""

import time

import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter

from ros_helpers import NodeProcess
from tray_transport.description import UR_JOINT_NAMES
from tray_transport.nodes.driver_client import DriverClient, spin_in_background
from tray_transport.trajectory import minimum_jerk, sample


@pytest.fixture(scope="module")
def sim_client():
    driver = NodeProcess.module("tray_transport.nodes.mock_ur5e_driver", "--ros-args", "-p", "fast_mode:=true")
    driver.wait_for_line("fast mode on simulated time", timeout=30)
    rclpy.init()
    node = rclpy.create_node("fast_mode_test", parameter_overrides=[Parameter("use_sim_time", value=True)])
    executor, _ = spin_in_background(node)
    client = DriverClient(node)
    client.wait_for_joint_state(timeout=30)
    yield client
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()
    assert driver.stop() == 0


def test_simulated_time_runs_faster_than_the_wall_and_stamps_follow_it(sim_client):
    node = sim_client.node
    sim_before, wall_before = node.get_clock().now().nanoseconds, time.monotonic()
    time.sleep(2.0)
    sim_after, wall_after = node.get_clock().now().nanoseconds, time.monotonic()
    factor = (sim_after - sim_before) * 1e-9 / (wall_after - wall_before)
    print(f"simulated time at {factor:.2f}x the wall clock")
    assert factor > 2.0, f"simulated time ran at {factor:.2f}x the wall clock"
    stamps, _, _ = sim_client.record.between(sim_before, sim_after)
    assert np.all(np.diff(stamps) == 2_000_000)  # one controller period of simulated time each


def test_a_trajectory_stamped_in_simulated_time_executes_exactly(sim_client):
    node = sim_client.node
    q0 = sim_client.wait_for_joint_state()
    plan = minimum_jerk(UR_JOINT_NAMES, q0, q0 + 0.3, 2.0, 20)
    wall_start = time.monotonic()
    start_ns = sim_client.send(plan, start_in=0.2)
    while node.get_clock().now().nanoseconds < start_ns + int(2.3e9):
        time.sleep(0.01)
    wall = time.monotonic() - wall_start
    stamps, positions, _ = sim_client.record.between(start_ns, start_ns + int(2.2e9))
    expected, _, _ = sample(plan.with_start_state(q0), (stamps - start_ns) * 1e-9)
    assert np.abs(positions - expected).max() <= 1e-6
    assert wall < 2.2, f"a 2.2 s motion took {wall:.2f} s of wall time"
