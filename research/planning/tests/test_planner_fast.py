"""The prototype planner: same answers as the planner on main where its changes keep the search's decisions,
every returned trajectory safe by the benchmark's independent 500 Hz check, the time limit honoured."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from research.planning import planner_fast
from tray_transport.friction import FrictionModel, TransportedObject
from tray_transport.planner import TransportPlanner, TransportProblem
from tray_transport.robot import TrayRobot, level_tray_pose

sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "bench"))
import bench_planner_general as bench  # noqa: E402


@pytest.fixture(scope="module")
def robot():
    return TrayRobot()


@pytest.fixture(scope="module")
def paper(robot):
    q_start = robot.ik_tray_nearest(level_tray_pose(bench.PAPER_START), seed=[0.55, -2.75, -1.07, -0.88, -1.57, -2.1])
    q_goal = robot.ik_tray_nearest(level_tray_pose(bench.PAPER_GOAL), seed=q_start)
    return q_start, q_goal


def _problem(paper, mu_s=0.21, **changes):
    return TransportProblem(paper[0], paper[1], [TransportedObject("cube", (0.0, 0.0, 0.025), mu_s)],
                            FrictionModel.coulomb(), **changes)


def _independently_safe(robot, planner, task, problem, plan):
    check = bench.independent_check(robot, planner.settings, task, problem, plan)
    assert check["friction_violations"] == 0 and check["lift_off_violations"] == 0, check
    assert check["joint_limits"] == "ok", check
    assert check["end_position_error_m"] < 1e-6 and check["end_rotation_error"] < 1e-6, check
    return check


def test_default_changes_keep_mains_duration_and_are_safe(robot, paper):
    task = bench.paper_tasks()[1]  # cube, mu_s 0.21
    problem = _problem(paper)
    reference = TransportPlanner(robot).plan(problem)
    fast = planner_fast.TransportPlanner(robot)
    plan = fast.plan(problem)
    assert plan.success and plan.time_optimal
    assert math.isclose(plan.duration, reference.duration, rel_tol=0, abs_tol=1e-9)
    _independently_safe(robot, fast, task, problem, plan)


def test_baseline_factory_is_the_planner_on_main(robot, paper):
    problem = _problem(paper, mu_s=0.30)
    reference = TransportPlanner(robot).plan(problem)
    plan = planner_fast.baseline(robot).plan(problem)
    assert plan.duration == reference.duration and plan.qp_solves == reference.qp_solves


def test_fast_sampling_is_the_waypoint_cubic(robot):
    """The 500 Hz samples from the waypoint states equal the planner's affine state maps."""
    u = np.random.default_rng(2).normal(size=(31, 6))
    q_start = np.array([0.5, -2.0, -1.0, -1.0, -1.5, -2.0])
    reference = planner_fast.baseline(robot).sample(q_start, u, 0.031, 500.0)
    fast = planner_fast.TransportPlanner(robot).sample(q_start, u, 0.031, 500.0)
    for a, b in zip(reference, fast):
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-12)


def test_time_limit_gives_the_best_verified_so_far(robot, paper):
    task = bench.paper_tasks()[1]
    problem = _problem(paper, max_planning_time=0.05)
    fast = planner_fast.TransportPlanner(robot)
    plan = fast.plan(problem)
    if plan.success:  # anytime: a verified trajectory, not proven time-optimal, with the bracket it lies in
        assert not plan.time_optimal
        assert plan.duration_infeasible_below < plan.duration
        _independently_safe(robot, fast, task, problem, plan)
    else:
        assert "planning time limit reached" in plan.message


@pytest.mark.parametrize("factory", ["engineering_safe_tight", "engineering_cache"])
def test_search_variants_return_safe_time_optimal_plans(robot, paper, factory):
    """The variants that change the search's path: still solved and verified for their own request."""
    task = bench.paper_tasks()[1]
    planner = getattr(planner_fast, factory)(robot)
    for mu_s in (0.21, 0.22):  # the second starts from the first's plan when the planner has a cache
        problem = _problem(paper, mu_s=mu_s)
        task.objects = problem.objects
        plan = planner.plan(problem)
        assert plan.success and plan.time_optimal, plan.message
        assert plan.duration_infeasible_below <= plan.duration
        _independently_safe(robot, planner, task, problem, plan)


def test_solution_cache_prefers_the_nearest_similar_plan():
    cache = planner_fast.SolutionCache(max_distance=0.5)
    problem = TransportProblem(np.zeros(6), np.ones(6), [TransportedObject("a", (0, 0, 0.02), 0.2)])
    cache.add(np.zeros(6), np.ones(6), problem, 0.03, np.zeros((31, 6)))
    cache.add(np.zeros(6), np.ones(6) + 0.3, problem, 0.04, np.zeros((31, 6)))
    assert cache.nearest(np.zeros(6), np.ones(6) + 0.25, problem).t_step == 0.04
    assert cache.nearest(np.zeros(6), np.ones(6) + 2.0, problem) is None
    other = TransportProblem(np.zeros(6), np.ones(6), problem.objects, None)
    assert cache.nearest(np.zeros(6), np.ones(6), other) is None  # another friction model
