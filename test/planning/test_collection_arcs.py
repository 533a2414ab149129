"""Collection arcs: the planner's transport at a constant friction level asks at most level * mu_s of the
reference coupon, which slides on it at the tray speeds transports reach (issue #17), and whose demand is
the tray origin's (what the slip detector reports)."""

import numpy as np
import pytest

from tray_transport.data.collection import CollectionGrid
from tray_transport.model.description import PAPER_START_POSITIONS
from tray_transport.model.robot import BASE_FROM_BASE_LINK, TrayRobot, level_tray_pose
from tray_transport.physics.inertial import inertial_kinematics
from tray_transport.physics.tray_motion import robot_tray_motion, specific_force_split
from tray_transport.planning.collection_arcs import constant_alpha_arc
from tray_transport.planning.time_search import TransportPlanner
from tray_transport.resources import DEFAULT_COLLECTION_GRID
from tray_transport.sim.tray_physics import VibrationModel


@pytest.fixture(scope="module")
def setup():
    robot = TrayRobot()
    grid = CollectionGrid.load(DEFAULT_COLLECTION_GRID)
    q_start = robot.ik_tray_nearest(level_tray_pose(grid.arcs.start), seed=np.array(PAPER_START_POSITIONS))
    return robot, TransportPlanner(robot), grid, q_start


@pytest.mark.parametrize("level, slower_than", [(0.95, 0.8), (0.45, 1.6)])
def test_an_arc_keeps_the_demand_at_its_level_and_slides_the_glass_where_alpha_true_falls_below_it(
    setup, level, slower_than
):
    robot, planner, grid, q_start = setup
    reference = grid.arcs.reference(level)
    trajectory = constant_alpha_arc(planner, q_start, grid.arcs.goal, reference)
    end = robot.tray_pose(trajectory.positions[-1])[:3, 3]
    np.testing.assert_allclose(end, grid.arcs.goal, atol=2e-3)
    kin = inertial_kinematics(
        robot,
        trajectory.positions,
        trajectory.velocities,
        trajectory.accelerations,
        np.array([reference.centroid]),
        derivatives=False,
    )
    force, normal = kin.acceleration[:, 0], kin.normal
    s = np.einsum("ij,ij->i", force, normal)
    ratio = np.linalg.norm(force - s[:, None] * normal, axis=1) / (s * reference.mu_s / level)  # over the true mu_s
    speed = np.linalg.norm(kin.velocity[:, 0], axis=1)
    assert np.max(ratio) <= level * 1.02  # the Coulomb cone of level * mu_s, at the waypoints
    assert speed.max() > 1.4  # the transports' speeds
    truth = VibrationModel().alpha_true(speed, reference.mu_s)
    sliding = np.flatnonzero(ratio >= truth)
    assert len(sliding), "the glass holds on the whole arc"
    assert speed[sliding[0]] < slower_than
    if level < 0.5:
        assert speed[sliding[0]] > 1.2  # a slip beyond every collection line's (<= 0.5 m/s)
    # The coupon's demand is the tray origin's, which is what the slip detector reports (the trainer
    # splits the origin's specific force): within 0.02 of alpha about the slip (two waypoints either side).
    near = range(max(sliding[0] - 2, 0), min(sliding[0] + 3, len(speed)))
    for k in near:
        q, qd, qdd = trajectory.positions[k], trajectory.velocities[k], trajectory.accelerations[k]
        motion = robot_tray_motion(robot, q, qd, qdd)
        s0, t0 = specific_force_split(robot.tray_normal(q), BASE_FROM_BASE_LINK @ motion.acceleration)
        assert t0 / (s0 * reference.mu_s / level) == pytest.approx(ratio[k], abs=0.02)
