"""The 500 Hz check against an independent sampling: the controller's quintic through the points."""

import numpy as np
import pytest

from planning.test_planner import CUBE, GOAL, START
from tray_transport.model.robot import TrayRobot, level_tray_pose
from tray_transport.model.trajectory import sample
from tray_transport.physics.friction import FrictionModel, friction_margin
from tray_transport.planning import PlannerSettings, TransportPlanner, TransportProblem
from tray_transport.planning.grid import Grid
from tray_transport.planning.verification import Verification, sample_motion


@pytest.fixture(scope="module")
def planned():
    robot, settings = TrayRobot(), PlannerSettings()
    q_start = robot.ik_tray_nearest(level_tray_pose(START), seed=[0.55, -2.75, -1.07, -0.88, -1.57, -2.1])
    q_goal = robot.ik_tray_nearest(level_tray_pose(GOAL), seed=q_start)
    problem = TransportProblem(q_start, q_goal, [CUBE], FrictionModel.coulomb())
    plan = TransportPlanner(robot, settings).plan(problem)
    assert plan.success, plan.message
    return robot, settings, problem, plan


def controller_margins(robot, plan, q_start, rate=500.0):
    """Times and the exact Coulomb margin of the cube along the JTC's quintic through the plan's points."""
    trajectory = plan.trajectory(robot.joint_names).with_start_state(q_start)
    times = np.append(np.arange(0.0, trajectory.duration, 1.0 / rate), trajectory.duration)
    q, qd, qdd = sample(trajectory, times)
    margins, _ = friction_margin(robot, q, qd, qdd, [CUBE.centroid], [CUBE.mu_s], FrictionModel.coulomb())
    return times, margins[:, 0]


def test_the_check_passes_what_the_controller_executes_safely(planned):
    robot, settings, problem, plan = planned
    check = Verification(robot, settings, problem, problem.q_start)(plan.accelerations[1:-1], plan.t_step)
    _, margins = controller_margins(robot, plan, problem.q_start)
    assert check.ok and len(check.points) == 0
    assert margins.min() >= 0.0
    # The same minimum margin, up to the goal snap of the last point (the QP meets it to 1e-9).
    assert check.min_margin == pytest.approx(margins.min(), abs=1e-5)


def test_the_check_finds_where_a_faster_motion_slips(planned):
    """The optimum run 5 % faster on the same path slips; each added point lies in a run of slipping samples."""
    robot, settings, problem, plan = planned
    t_fast = 0.95 * plan.t_step
    u_fast = plan.accelerations[1:-1] * (plan.t_step / t_fast) ** 2
    check = Verification(robot, settings, problem, problem.q_start)(u_fast, t_fast)
    fast = TransportPlanner(robot, settings).states(problem.q_start, u_fast, t_fast)
    faster = type(plan)(True, "", t_fast, *fast)
    times, margins = controller_margins(robot, faster, problem.q_start)
    assert not check.ok and len(check.points) >= 1
    assert check.min_margin == pytest.approx(margins.min(), abs=1e-6)
    for point in check.points:
        sample_index = int(np.argmin(np.abs(times - point * t_fast)))
        assert margins[sample_index] < 0.0, f"added point at {point * t_fast:.3f} s does not slip"
    assert len(check.points) <= np.count_nonzero(np.diff((margins < 0.0).astype(int)) == 1) + 1


def test_a_velocity_beyond_the_limit_fails_the_check_without_objects(planned):
    robot, settings, problem, plan = planned
    free = TransportProblem(problem.q_start, problem.q_goal, [], None)
    t_fast = 0.5 * plan.t_step
    u_fast = plan.accelerations[1:-1] * (plan.t_step / t_fast) ** 2
    _, qd, _ = TransportPlanner(robot, settings).states(problem.q_start, u_fast, t_fast)
    assert np.abs(qd).max() > robot.velocity_limit.max()  # the independent reason it must fail
    check = Verification(robot, settings, free, problem.q_start)(u_fast, t_fast)
    assert not check.ok and check.min_margin == np.inf


def test_the_samples_are_the_grid_maps_at_the_sample_times():
    """The waypoint cubic the check samples is the planner's affine state maps at those times."""
    u = np.random.default_rng(2).normal(size=(31, 6))
    q_start = np.array([0.5, -2.0, -1.0, -1.0, -1.5, -2.0])
    times, q, qd, qdd = sample_motion(32, q_start, u, 0.031, 500.0)
    assert times[0] == 0.0 and times[-1] == pytest.approx(32 * 0.031) and np.all(np.diff(times) > 0)
    eq, ev, ea = Grid(32, 0.031).at(times / 0.031)
    np.testing.assert_allclose(q, q_start + eq @ u, rtol=0, atol=1e-12)
    np.testing.assert_allclose(qd, ev @ u, rtol=0, atol=1e-12)
    np.testing.assert_allclose(qdd, ea @ u, rtol=0, atol=1e-12)
