"""The t_step search's outcomes: each way a plan can end has its PlanOutcome."""

import numpy as np
import pytest

from planning.test_planner import CUBE, GOAL, START
from tray_transport.model.robot import TrayRobot, level_tray_pose
from tray_transport.physics.friction import FrictionModel
from tray_transport.planning import PlannerSettings, PlanOutcome, TransportPlanner, TransportProblem
from tray_transport.planning.problem import StepResult, StepStatus
from tray_transport.planning.time_search import SearchTotals


@pytest.fixture(scope="module")
def planner():
    return TransportPlanner(TrayRobot())


@pytest.fixture(scope="module")
def endpoints(planner):
    robot = planner.robot
    q_start = robot.ik_tray_nearest(level_tray_pose(START), seed=[0.55, -2.75, -1.07, -0.88, -1.57, -2.1])
    return q_start, robot.ik_tray_nearest(level_tray_pose(GOAL), seed=q_start)


@pytest.fixture(scope="module")
def optimum(planner, endpoints):
    return planner.plan(TransportProblem(*endpoints, [CUBE], FrictionModel.coulomb()))


def test_a_converged_search_is_time_optimal(optimum):
    assert optimum.outcome is PlanOutcome.TIME_OPTIMAL and optimum.success and optimum.time_optimal
    assert optimum.search_steps >= 2 and optimum.qp_solves >= optimum.sqp_iterations >= 1


def test_a_requested_duration_and_one_below_the_bound(planner, endpoints, optimum):
    requested = planner.plan(TransportProblem(*endpoints, [CUBE], duration=1.25 * optimum.duration))
    assert requested.outcome is PlanOutcome.REQUESTED_DURATION and requested.success and not requested.time_optimal
    refused = planner.plan(TransportProblem(*endpoints, [CUBE], duration=0.1))
    assert refused.outcome is PlanOutcome.INFEASIBLE and not refused.success and refused.search_steps == 0


@pytest.mark.parametrize(
    "change",
    [{"duration": -1.0}, {"max_planning_time": -1.0}, {"q_start": np.full(6, np.nan)}, {"q_goal": np.zeros(5)}],
    ids=["duration", "time limit", "start", "goal"],
)
def test_bad_input_is_an_invalid_request(planner, endpoints, change):
    problem = TransportProblem(*endpoints, [CUBE])
    for name, value in change.items():
        setattr(problem, name, value)
    plan = planner.plan(problem)
    assert plan.outcome is PlanOutcome.INVALID_REQUEST and not plan.success and plan.positions is None


def test_the_time_limit_ends_with_the_best_found_or_nothing(endpoints, optimum):
    planner = TransportPlanner(TrayRobot(), PlannerSettings(max_planning_time=0.001))
    plan = planner.plan(TransportProblem(*endpoints, [CUBE]))
    # 1 ms: at most one unit of work ran, too little to find anything.
    assert plan.outcome is PlanOutcome.TIME_LIMIT and not plan.success
    for limit in (0.3 * optimum.planning_time, 0.6 * optimum.planning_time):
        plan = TransportPlanner(TrayRobot()).plan(TransportProblem(*endpoints, [CUBE], max_planning_time=limit))
        assert plan.outcome in (PlanOutcome.BEST_FOUND, PlanOutcome.TIME_LIMIT, PlanOutcome.TIME_OPTIMAL)
        assert plan.success == (plan.outcome is not PlanOutcome.TIME_LIMIT)
        if plan.outcome is PlanOutcome.BEST_FOUND:
            assert plan.duration >= optimum.duration - 32 * PlannerSettings().t_step_tolerance


def test_search_totals_add_up_the_steps():
    totals = SearchTotals()
    totals.add(StepResult(StepStatus.FEASIBLE, "feasible", 3, 4))
    totals.add(StepResult.of(StepStatus.STALLED, 2, 5, "0.1 m/s^2"))
    assert (totals.iterations, totals.qp_solves, totals.steps) == (5, 9, 2)
    assert StepResult.of(StepStatus.STALLED, 2, 5, "0.1 m/s^2").message == "constraint violation stalls at 0.1 m/s^2"
