"""Fast mode: the mock driver on simulated time (/clock), faster than real time.

How much faster depends on the machine and its load (bench/bench_driver_rates.py measures
it); what is asserted here holds on any machine: the clock is the simulated one and advances
in whole ticks, one joint state is published per controller period of it with none missing,
and a trajectory stamped in simulated time executes exactly.
"""

import threading
import time

import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from helpers.ros import NodeProcess
from tray_transport.model.description import UR_JOINT_NAMES
from tray_transport.model.trajectory import minimum_jerk, sample
from tray_transport.ros.conversions import time_to_nanoseconds
from tray_transport.ros.driver_client import DriverClient, spin_in_background

PERIOD_NS = 2_000_000  # one controller period at 500 Hz
STEPS_PER_TICK = 10  # fast_mode_steps_per_tick's default: the clock advances 20 ms per tick
SIM_START_NS = 1_000_000_000_000  # simulated time starts at 1000 s
DEADLINE_S = 60.0  # wall time for anything to happen, however loaded the machine


class ClockRecord:
    """Every /clock value received (ns), in arrival order."""

    def __init__(self, node):
        self.values: list[int] = []
        self._lock = threading.Lock()
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        node.create_subscription(Clock, "/clock", self._add, qos)

    def _add(self, msg: Clock) -> None:
        with self._lock:
            self.values.append(time_to_nanoseconds(msg.clock))

    def between(self, start_ns: int, end_ns: int) -> np.ndarray:
        with self._lock:
            values = np.array(self.values, dtype=np.int64)
        return values[(values >= start_ns) & (values <= end_ns)]


@pytest.fixture(scope="module")
def sim_client():
    driver = NodeProcess.module("tray_transport.ros.mock_ur5e_driver_node", "--ros-args", "-p", "fast_mode:=true")
    driver.wait_for_line("fast mode on simulated time", timeout=30)
    rclpy.init()
    node = rclpy.create_node("fast_mode_test", parameter_overrides=[Parameter("use_sim_time", value=True)])
    clock = ClockRecord(node)
    executor, _ = spin_in_background(node)
    client = DriverClient(node)
    client.wait_for_joint_state(timeout=30)
    # The node's clock reads 0 until its time source has taken a first /clock.
    wait_for(lambda: sim_now(client) >= SIM_START_NS, "the node's clock on /clock")
    yield client, clock, driver
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()
    assert driver.stop() == 0


def sim_now(client) -> int:
    return client.node.get_clock().now().nanoseconds


def wait_for(condition, what: str) -> None:
    deadline = time.monotonic() + DEADLINE_S
    while not condition():
        assert time.monotonic() < deadline, f"{what}: not within {DEADLINE_S} s of wall time"
        time.sleep(0.01)


def wait_until_recorded(client, stamp_ns: int) -> None:
    """Until the record holds the states up to stamp_ns (ns, simulated)."""
    wait_for(lambda: (client.record.latest() or (0,))[0] >= stamp_ns, f"joint states up to {stamp_ns} ns")


def test_the_clock_advances_in_whole_ticks_with_one_state_per_controller_period(sim_client):
    client, clock, _ = sim_client
    sim_before, wall_before = sim_now(client), time.monotonic()
    wait_for(lambda: sim_now(client) >= sim_before + int(1e9), "1 s of simulated time")
    sim_after, wall_after = sim_now(client), time.monotonic()
    print(
        f"simulated time at {(sim_after - sim_before) * 1e-9 / (wall_after - wall_before):.2f}x the wall clock "
        "(measured, not asserted: bench/bench_driver_rates.py)"
    )
    wait_until_recorded(client, sim_after)

    for now in (sim_before, sim_after):  # the node's clock: the last /clock, the end of a tick
        assert now >= SIM_START_NS and (now - SIM_START_NS) % (STEPS_PER_TICK * PERIOD_NS) == 0
    ticks = clock.between(sim_before, sim_after)
    assert len(ticks) >= 2
    steps = np.diff(ticks)
    assert np.all(steps > 0) and np.all(steps % (STEPS_PER_TICK * PERIOD_NS) == 0), np.unique(steps)

    stamps, _, _ = client.record.between(sim_before, sim_after)
    # Every controller period of simulated time published once and received: none missing, none twice.
    assert stamps[0] == sim_before and stamps[-1] == sim_after
    assert np.all(np.diff(stamps) == PERIOD_NS), np.unique(np.diff(stamps))
    assert len(stamps) == (sim_after - sim_before) // PERIOD_NS + 1
    assert set(ticks.tolist()) <= set(stamps.tolist())  # each /clock is the stamp of its tick's last state


def test_a_trajectory_stamped_in_simulated_time_executes_exactly(sim_client):
    client, _, driver = sim_client
    q0 = client.wait_for_joint_state()
    plan = minimum_jerk(UR_JOINT_NAMES, q0, q0 + 0.3, 2.0, 20)
    # 5 s of simulated time to arrive in: at the fast mode's rate that is still a generous wall time.
    lines_before = len(driver.lines)
    start_ns = client.send(plan, start_in=5.0)
    line = driver.wait_for_line("executing a trajectory", timeout=DEADLINE_S, after=lines_before)
    assert "starting in +" in line, f"the trajectory arrived after its start time: {line}"
    end_ns = start_ns + int(2.2e9)
    wait_for(lambda: sim_now(client) >= end_ns, "the end of the motion in simulated time")
    wait_until_recorded(client, end_ns)

    stamps, positions, _ = client.record.between(start_ns, end_ns)
    # On a loaded machine a lagging subscriber may lose states: check the ones it got, on the grid.
    assert len(stamps) >= 100, f"{len(stamps)} joint states received over the 2.2 s of the motion"
    assert np.all(np.diff(stamps) > 0) and np.all((stamps - SIM_START_NS) % PERIOD_NS == 0)
    print(f"{len(stamps)} of {(end_ns - start_ns) // PERIOD_NS + 1} states of the motion received")
    expected, _, _ = sample(plan.with_start_state(q0), (stamps - start_ns) * 1e-9)
    assert np.abs(positions - expected).max() <= 1e-6
    np.testing.assert_allclose(positions[-1], q0 + 0.3, atol=1e-9)  # at rest at the goal after 2 s
