"""Motion states and the demand ratio ||t|| / (mu_s a.n) against closed forms: a level line, a tilted tray,
a turning tray."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tray_transport.data.collection import line_joint_trajectory, straight_line_profile
from tray_transport.hearing.motion_state import bin_times, demand_ratio, motion_states, object_demand
from tray_transport.model.description import PAPER_START_POSITIONS
from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import TrayRobot, level_tray_pose
from tray_transport.model.trajectory import JointTrajectoryData
from tray_transport.physics.friction import STANDARD_GRAVITY

LINE = ((0.20, 0.60, 0.20), (-0.30, 0.60, 0.20))


@pytest.fixture(scope="module")
def robot():
    return TrayRobot()


def held_tilted(robot: TrayRobot, theta: float) -> JointTrajectoryData:
    """One second at rest with the tray tilted by theta (rad) about its x axis, at (0, 0.55, 0.25) m."""
    level = robot.ik_tray_nearest(level_tray_pose((0.0, 0.55, 0.25)), seed=np.array(PAPER_START_POSITIONS))
    tilt = np.eye(4)
    tilt[1:3, 1:3] = [[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]]
    q = robot.ik_tray_nearest(robot.tray_pose(level) @ tilt, seed=level)
    return JointTrajectoryData(
        robot.joint_names, np.array([0.0, 1.0]), np.vstack([q, q]), np.zeros((2, 6)), np.zeros((2, 6))
    )


def test_on_a_level_line_the_ratio_is_the_papers_acceleration_over_mu_g(robot):
    profile = straight_line_profile(*LINE, 2.5, 10.0)
    seed = robot.ik_tray_nearest(level_tray_pose(LINE[0]), seed=np.array(PAPER_START_POSITIONS))
    executed = line_joint_trajectory(robot, profile, seed).with_start_state(seed)
    cube = TransportedObject("cube", (0.0, 0.0, 0.025), 0.21)
    times = bin_times(profile.duration)
    states = motion_states(robot, executed, times, [cube])
    paper = np.array([np.linalg.norm(profile.at(t)[1]) for t in times]) / (0.21 * STANDARD_GRAVITY)
    moving = paper > 0.2
    np.testing.assert_allclose(states.demand_ratios[moving, 0], paper[moving], rtol=0.01)
    # The paper's Fig. 3 onset: 0.294 s into the a_lim 2.5 m/s^2 line, |a| = 2.5 m/s^2.
    demand = object_demand(robot, executed, 0.294, [cube])
    assert demand.ratios[0] == pytest.approx(2.5 / (0.21 * STANDARD_GRAVITY), rel=0.01)
    assert demand.speeds[0] == pytest.approx(np.linalg.norm(profile.at(0.294)[0]), rel=0.01)
    np.testing.assert_allclose(
        states.tray_speed[moving], profile.speed()[np.searchsorted(profile.times, times[moving])], rtol=0.02, atol=0.005
    )


def test_on_a_tray_tilted_at_rest_the_ratio_is_tan_theta_over_mu(robot):
    theta = 0.15
    held = held_tilted(robot, theta)
    objects = [TransportedObject("a", (0.0, 0.0, 0.03), 0.3), TransportedObject("b", (0.05, 0.02, 0.02), 0.5)]
    demand = object_demand(robot, held, 0.5, objects)
    np.testing.assert_allclose(demand.ratios, [math.tan(theta) / 0.3, math.tan(theta) / 0.5], rtol=1e-9)
    assert demand.worst == 0 and demand.names == ("a", "b")


def test_on_a_tray_turning_about_its_normal_the_ratio_is_centripetal(robot):
    """The last joint turns a level tray about its normal at omega: an object r off the axis needs omega^2 r."""
    q0 = robot.ik_tray_nearest(level_tray_pose((0.1, 0.5, 0.25)), seed=np.array(PAPER_START_POSITIONS))
    omega, radius, mu = 2.0, 0.08, 0.25
    times = np.linspace(0.0, 1.0, 11)
    positions = q0 + np.outer(times, [0, 0, 0, 0, 0, omega])
    velocities = np.tile([0, 0, 0, 0, 0, omega], (len(times), 1)).astype(float)
    turning = JointTrajectoryData(robot.joint_names, times, positions, velocities, np.zeros_like(velocities))
    demand = object_demand(robot, turning, 0.5, [TransportedObject("c", (radius, 0.0, 0.02), mu)])
    assert demand.ratios[0] == pytest.approx(omega**2 * radius / (mu * STANDARD_GRAVITY), rel=1e-6)
    assert demand.speeds[0] == pytest.approx(omega * radius, rel=1e-6)


def test_an_object_not_pressed_on_the_tray_has_an_infinite_ratio():
    ratios = demand_ratio(np.array([9.81, 0.0, -1.0]), np.array([1.0, 1.0, 1.0]), 0.5)
    assert ratios[0] == pytest.approx(1.0 / (0.5 * 9.81))
    assert np.isinf(ratios[1]) and np.isinf(ratios[2])


def test_bins_lie_on_the_controller_grid():
    times = bin_times(1.0005, lead=0.1, tail=0.1)
    np.testing.assert_allclose(times / 0.002, np.round(times / 0.002), atol=1e-9)
    assert times[0] == pytest.approx(-0.1) and times[-1] <= 1.1005 + 1e-12 and 0.0 in np.round(times, 12)
