"""The SQP at one t_step: feasible above the optimum, infeasible well below it, polish, deadline."""

import numpy as np
import pytest

from planning.test_planner import CUBE, GOAL, START, check_executed_motion
from tray_transport.model.robot import TrayRobot, level_tray_pose
from tray_transport.physics.friction import FrictionModel
from tray_transport.planning import PlannerSettings, TransportPlanner, TransportProblem
from tray_transport.planning.constraints import StepConstraints
from tray_transport.planning.deadline import Deadline
from tray_transport.planning.fixed_step_sqp import FixedStepSQP
from tray_transport.planning.problem import PlanResult, StepStatus
from tray_transport.planning.time_search import minimum_jerk_guess
from tray_transport.planning.verification import Verification
from tray_transport.planning.working_set_qp import WorkingSetQP


@pytest.fixture(scope="module")
def setup():
    robot, settings = TrayRobot(), PlannerSettings()
    q_start = robot.ik_tray_nearest(level_tray_pose(START), seed=[0.55, -2.75, -1.07, -0.88, -1.57, -2.1])
    q_goal = robot.ik_tray_nearest(level_tray_pose(GOAL), seed=q_start)
    problem = TransportProblem(q_start, q_goal, [CUBE], FrictionModel.coulomb())
    optimum = TransportPlanner(robot, settings).plan(problem)
    assert optimum.success, optimum.message
    return robot, settings, problem, optimum


def sqp_at(setup, t_step) -> FixedStepSQP:
    robot, settings, problem, _ = setup
    constraints = StepConstraints(robot, settings, problem, problem.q_start, problem.q_goal, t_step)
    verify = Verification(robot, settings, problem, problem.q_start)
    return FixedStepSQP(constraints, WorkingSetQP(settings), verify, [])


def as_plan(robot, t_step, u, q_start, q_goal) -> PlanResult:
    q, qd, qdd = TransportPlanner(robot).states(q_start, u, t_step)
    q[-1], qd[-1], qdd[-1] = q_goal, 0.0, 0.0
    return PlanResult(True, "", t_step, q, qd, qdd)


def test_a_t_step_above_the_optimum_is_feasible_from_the_minimum_jerk_guess(setup):
    robot, settings, problem, optimum = setup
    t_step = 1.15 * optimum.t_step
    step = sqp_at(setup, t_step).run(minimum_jerk_guess(32, problem.q_start, problem.q_goal, t_step), Deadline())
    assert step.feasible and step.status is StepStatus.FEASIBLE, step.message
    assert step.iterations >= 1 and step.qp_solves >= step.iterations
    plan = as_plan(robot, t_step, step.u, problem.q_start, problem.q_goal)
    _, margins = check_executed_motion(robot, plan, problem.q_start, [CUBE], FrictionModel.coulomb())
    assert step.min_margin == pytest.approx(margins.min(), abs=1e-5)


def test_a_t_step_far_below_the_optimum_is_infeasible(setup):
    _, _, problem, optimum = setup
    t_step = 0.8 * optimum.t_step
    warm = optimum.accelerations[1:-1] * (optimum.t_step / t_step) ** 2
    step = sqp_at(setup, t_step).run(warm, Deadline())
    assert not step.feasible and step.u is None
    assert step.status not in (StepStatus.TIME_LIMIT, StepStatus.FEASIBLE, StepStatus.WARM_START_FEASIBLE)
    assert step.message.startswith(step.status.value)


def test_a_free_motion_slowed_down_is_feasible_without_a_qp(setup):
    """Without friction rows, the same path slower keeps every joint limit: the warm start is the answer.

    (With objects it need not be: the optimum tilts the tray against accelerations it no longer has.)
    """
    robot, settings, problem, _ = setup
    free = TransportProblem(problem.q_start, problem.q_goal, [], None)
    fastest = TransportPlanner(robot, settings).plan(free)
    assert fastest.success
    t_step = 1.1 * fastest.t_step
    constraints = StepConstraints(robot, settings, free, free.q_start, free.q_goal, t_step)
    sqp = FixedStepSQP(constraints, WorkingSetQP(settings), Verification(robot, settings, free, free.q_start), [])
    step = sqp.run(fastest.accelerations[1:-1] * (fastest.t_step / t_step) ** 2, Deadline())
    assert step.status is StepStatus.WARM_START_FEASIBLE and step.qp_solves == 0 and step.iterations == 0


def test_polish_lowers_the_jerk_and_stays_feasible(setup):
    robot, settings, problem, optimum = setup
    t_step = 1.05 * optimum.t_step
    sqp = sqp_at(setup, t_step)
    step = sqp.run(minimum_jerk_guess(32, problem.q_start, problem.q_goal, t_step), Deadline())
    assert step.feasible
    polished = sqp.polish(step.u, Deadline())
    assert polished is not None and polished.feasible

    def jerk_cost(u):
        q, qd, qdd = TransportPlanner(robot).states(problem.q_start, u, t_step)
        return np.sum((np.diff(qdd, axis=0) / t_step / settings.jerk_limit) ** 2)

    assert jerk_cost(polished.u) < jerk_cost(step.u)
    plan = as_plan(robot, t_step, polished.u, problem.q_start, problem.q_goal)
    check_executed_motion(robot, plan, problem.q_start, [CUBE], FrictionModel.coulomb())


def test_a_passed_deadline_runs_no_qp(setup):
    _, _, problem, optimum = setup
    late = Deadline(0.0)
    while not late.passed():
        pass
    step = sqp_at(setup, optimum.t_step).run(minimum_jerk_guess(32, problem.q_start, problem.q_goal, 0.05), late)
    assert step.status is StepStatus.TIME_LIMIT and step.qp_solves == 0 and step.u is None
    assert sqp_at(setup, optimum.t_step).polish(optimum.accelerations[1:-1], late) is None
