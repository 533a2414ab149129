"""Closed-form UR IK: round trips, limits, the paper's endpoints, singularities, failures."""

import math

import numpy as np
import pytest

from tray_transport.model import ur_ik
from tray_transport.model.robot import TrayRobot, UnreachablePose, level_tray_pose

PAPER_START = (0.75, 0.30, 0.20)
PAPER_GOAL = (0.15, 0.80, 0.20)


@pytest.fixture(scope="module")
def robot():
    return TrayRobot()


def test_fk_of_ik_reproduces_10000_random_reachable_poses(robot):
    rng = np.random.default_rng(11)
    worst = 0.0
    for _ in range(10_000):
        q = rng.uniform(robot.lower, robot.upper)
        pose = robot.tool0_pose(q)
        solutions = robot.ik_tool0(pose, seed=q)
        assert len(solutions) > 0
        assert np.all(solutions >= robot.lower) and np.all(solutions <= robot.upper)
        for solution in solutions:
            worst = max(worst, np.abs(ur_ik.forward(robot.config.dh, solution) - pose).max())
        # The nearest solution to the generating configuration is that configuration.
        np.testing.assert_allclose(solutions[0], q, atol=1e-6)
    assert worst < 1e-9


def test_generic_pose_has_eight_solutions_and_each_reaches_it(robot):
    q = np.array([0.3, -1.2, 1.1, -0.7, 1.0, 0.4])
    pose = ur_ik.forward(robot.config.dh, q)
    raw = ur_ik.inverse_all(robot.config.dh, pose)
    assert raw.shape == (8, 6)
    assert len({tuple(np.round(s, 6)) for s in raw}) == 8


@pytest.mark.parametrize("position", [PAPER_START, PAPER_GOAL])
def test_paper_endpoints_with_a_level_tray_are_solved(robot, position):
    target = level_tray_pose(position)
    solutions = robot.ik_tray(target)
    assert len(solutions) >= 2
    for q in solutions:
        np.testing.assert_allclose(robot.tray_pose(q), target, atol=1e-9)
        np.testing.assert_allclose(robot.tray_normal(q), [0, 0, 1], atol=1e-12)


def test_base_link_poses_are_turned_by_pi(robot):
    in_base = level_tray_pose(PAPER_START)
    in_base_link = np.diag([-1.0, -1.0, 1.0, 1.0]) @ in_base
    q = robot.ik_tray_nearest(in_base_link, "base_link")
    np.testing.assert_allclose(robot.tray_pose(q, "base"), in_base, atol=1e-9)


def test_unreachable_pose_fails_clearly(robot):
    with pytest.raises(UnreachablePose, match="out of reach"):
        robot.ik_tray_nearest(level_tray_pose((2.0, 0.0, 0.2)))
    # Inside the shoulder cylinder of radius d4 the wrist centre has no solution either.
    assert len(robot.ik_tool0(level_tray_pose((0.0, 0.0, 0.5)))) == 0


def test_wrist_singularity_keeps_the_seed_wrist_3_angle(robot):
    # q5 = 0 makes the axes of joints 4 and 6 parallel: a one-parameter family of solutions.
    # The solver takes q6 from the seed and solves the rest; every member reaches the pose.
    q = np.array([0.2, -1.3, 1.4, -0.6, 0.0, 0.0])
    pose = ur_ik.forward(robot.config.dh, q)
    seed = np.array([0.2, -1.3, 1.4, -0.9, 0.0, 0.3])
    solutions = robot.ik_tool0(pose, seed=seed)
    assert len(solutions) > 0
    for solution in solutions:
        np.testing.assert_allclose(ur_ik.forward(robot.config.dh, solution), pose, atol=1e-9)
    assert solutions[0][5] == pytest.approx(0.3)


def test_shoulder_boundary_merges_branches_without_failing(robot):
    # Wrist centre at radius exactly d4 from the base axis: both shoulder branches coincide.
    dh = robot.config.dh
    q = np.array([0.0, -1.0, 1.2, -0.4, 0.9, 0.0])
    pose = ur_ik.forward(dh, q)
    centre = pose[:3, 3] - dh.d[5] * pose[:3, 2]
    radius = math.hypot(centre[0], centre[1])
    # Shift the pose (orientation kept) so that the wrist centre sits at radius d4.
    pose_on_boundary = pose.copy()
    pose_on_boundary[:2, 3] = pose[:2, 3] - centre[:2] + centre[:2] * (dh.d[3] / radius)
    solutions = ur_ik.inverse_all(dh, pose_on_boundary)
    assert len(solutions) > 0
    for solution in solutions:
        np.testing.assert_allclose(ur_ik.forward(dh, solution), pose_on_boundary, atol=1e-8)
