"""The planner's time limit: refused at once below the joint-limit bound, honoured to within one
QP, and anytime (the best verified trajectory when time runs out, flagged not time-optimal).

Two clocks: the wall clock on the real planner (the overrun against the longest QP measured in
the same run), and a virtual clock in which time passes only inside the planner's units of
work (a QP, a linearisation, a 500 Hz check), so that where the deadline is checked is tested
exactly, whatever the machine's load.
"""

import math
import time
import types

import numpy as np
import proxsuite
import pytest
import ruckig

import tray_transport.planning.constraints as constraints_module
import tray_transport.planning.deadline as deadline_module
import tray_transport.planning.verification as verification_module
import tray_transport.planning.working_set_qp as qp_module
from planning.test_planner import CUBE, GOAL, START, check_executed_motion
from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import TrayRobot, level_tray_pose
from tray_transport.physics.friction import FrictionModel
from tray_transport.planning import PlannerSettings, TransportPlanner, TransportProblem

FOUR = [
    TransportedObject(f"object{i}", (0.08 * math.cos(a), 0.08 * math.sin(a), 0.025), 0.21)
    for i, a in enumerate(np.arange(4) * math.pi / 2)
]


@pytest.fixture(scope="module")
def robot():
    return TrayRobot()


@pytest.fixture(scope="module")
def endpoints(robot):
    q_start = robot.ik_tray_nearest(level_tray_pose(START), seed=[0.55, -2.75, -1.07, -0.88, -1.57, -2.1])
    return q_start, robot.ik_tray_nearest(level_tray_pose(GOAL), seed=q_start)


@pytest.fixture(scope="module")
def unlimited(robot, endpoints):
    """The four-object task planned without a binding time limit: its optimum and its planning time."""
    plan = TransportPlanner(robot).plan(TransportProblem(*endpoints, FOUR, FrictionModel.coulomb()))
    assert plan.success and plan.time_optimal, plan.message
    return plan


def slowest_joint_time(robot, settings, q_start, q_goal) -> float:
    """Independent of the planner: each joint's time-optimal rest-to-rest move alone, the slowest (s)."""
    times = []
    for joint in range(6):
        otg, trajectory, params = ruckig.Ruckig(1), ruckig.Trajectory(1), ruckig.InputParameter(1)
        params.current_position, params.target_position = [q_start[joint]], [q_goal[joint]]
        params.max_velocity = [1.05 * settings.velocity_scale * robot.velocity_limit[joint]]
        params.max_acceleration, params.max_jerk = [settings.acceleration_limit], [settings.jerk_limit]
        assert otg.calculate(params, trajectory) in (ruckig.Result.Working, ruckig.Result.Finished)
        times.append(trajectory.duration)
    return max(times)


# Durations below the joint-limit bound ----------------------------------------------------------
@pytest.mark.parametrize("fraction", [1e-9, 0.5, 0.999])
def test_a_duration_below_the_joint_limit_bound_is_refused_at_once(robot, endpoints, fraction):
    planner = TransportPlanner(robot)
    bound = slowest_joint_time(robot, planner.settings, *endpoints)
    duration = 1e-9 if fraction == 1e-9 else fraction * bound
    plan = planner.plan(TransportProblem(*endpoints, [CUBE], FrictionModel.coulomb(), duration=duration))
    assert not plan.success
    assert f"no trajectory of {duration:.4f} s" in plan.message and f"at least {bound:.4f} s" in plan.message
    assert plan.search_steps == 0 and plan.sqp_iterations == 0 and plan.qp_solves == 0  # no SQP was run
    assert plan.duration_infeasible_below == pytest.approx(bound, rel=1e-9)


def test_a_duration_just_above_the_bound_is_planned_not_refused(robot, endpoints):
    # Without objects the joint limits are all there is: a duration 10 % above the slowest
    # joint's own move is feasible, and the bound must not refuse it.
    planner = TransportPlanner(robot)
    bound = slowest_joint_time(robot, planner.settings, *endpoints)
    plan = planner.plan(TransportProblem(*endpoints, [], None, duration=1.1 * bound))
    assert plan.success, plan.message
    assert plan.duration == pytest.approx(1.1 * bound, abs=1e-6)
    fastest = planner.plan(TransportProblem(*endpoints, [], None))
    assert fastest.success and fastest.duration >= bound  # the bound is a lower bound of the optimum


# The wall clock ---------------------------------------------------------------------------------
class TimedQPs:
    """proxsuite for the planner's QP module, with every QP's start and end (perf_counter, s) recorded."""

    def __init__(self):
        self.spans: list[list[float]] = []
        spans, real_qp = self.spans, proxsuite.proxqp.dense.QP

        class QP:
            def __init__(self, *args):
                object.__setattr__(self, "qp", real_qp(*args))

            def __getattr__(self, name):
                return getattr(self.qp, name)

            def init(self, *args):
                spans.append([time.perf_counter(), math.nan])
                return self.qp.init(*args)

            def solve(self, *args):
                try:
                    return self.qp.solve(*args)
                finally:
                    spans[-1][1] = time.perf_counter()

        self.proxqp = types.SimpleNamespace(
            dense=types.SimpleNamespace(QP=QP),
            InitialGuess=proxsuite.proxqp.InitialGuess,
            QPSolverOutput=proxsuite.proxqp.QPSolverOutput,
        )

    @property
    def longest(self) -> float:
        return max(end - start for start, end in self.spans)


def test_when_time_runs_out_the_best_verified_trajectory_is_returned_within_one_qp(
    robot, endpoints, unlimited, monkeypatch
):
    # A limit the task needs longer than: 40 % of what this machine took for it just now.
    limit = max(0.05, 0.4 * unlimited.planning_time)
    qps = TimedQPs()
    monkeypatch.setattr(qp_module, "proxsuite", qps)
    planner = TransportPlanner(robot, PlannerSettings(max_planning_time=limit))
    tolerance = planner.settings.horizon * planner.settings.t_step_tolerance
    overruns = []
    for _ in range(3):  # the wall clock: a run preempted just at its deadline is run again, twice at most
        qps.spans.clear()
        plan = planner.plan(TransportProblem(*endpoints, FOUR, FrictionModel.coulomb()))
        overrun = plan.planning_time - limit
        overruns.append((overrun, qps.longest))
        print(
            f"\nlimit {limit:.3f} s: planned {plan.planning_time:.3f} s, overrun {1e3 * overrun:.1f} ms, longest "
            f"of {len(qps.spans)} QPs {1e3 * qps.longest:.1f} ms; {plan.duration:.4f} s in "
            f"[{plan.duration_infeasible_below:.4f}, {plan.duration:.4f}], optimum {unlimited.duration:.4f} s"
        )
        assert plan.success, plan.message
        assert not plan.time_optimal and "not proven time-optimal" in plan.message
        # Feasible as executed, and an honest bracket around the optimum the full search finds.
        check_executed_motion(robot, plan, endpoints[0], FOUR, FrictionModel.coulomb())
        assert plan.duration_infeasible_below < unlimited.duration + tolerance
        assert plan.duration >= unlimited.duration - tolerance
        assert plan.duration_infeasible_below >= slowest_joint_time(robot, planner.settings, *endpoints) - 1e-9
        # Honoured to within one QP: what runs past the deadline is the unit of work in progress
        # (a QP, a linearisation or a 500 Hz check, each about a QP) and the line search after it.
        if overrun <= 3.0 * qps.longest:
            break
    else:
        pytest.fail(f"overruns (s) and longest QPs (s) of three runs: {overruns}")


def test_a_converged_search_is_time_optimal_with_a_closed_bracket(unlimited):
    width = 32 * PlannerSettings().t_step_tolerance
    assert unlimited.time_optimal and "time-optimal within" in unlimited.message
    assert unlimited.duration - width <= unlimited.duration_infeasible_below < unlimited.duration


# The virtual clock ------------------------------------------------------------------------------
UNIT_COST = {"qp": 0.010, "linearisation": 0.004, "check": 0.003}  # s of virtual time each


class VirtualClock:
    """time for the planner's clock (planning.deadline): its perf_counter advances only in the units charged to it."""

    def __init__(self):
        self.now = 0.0
        self.units: list[tuple[str, float]] = []  # (kind, virtual start time)

    def perf_counter(self) -> float:
        return self.now

    def charge(self, kind: str) -> None:
        self.units.append((kind, self.now))
        self.now += UNIT_COST[kind]


@pytest.fixture
def virtual_clock(monkeypatch):
    clock = VirtualClock()
    real_qp = proxsuite.proxqp.dense.QP

    class QP:
        def __init__(self, *args):
            object.__setattr__(self, "qp", real_qp(*args))

        def __getattr__(self, name):
            return getattr(self.qp, name)

        def solve(self, *args):
            clock.charge("qp")
            return self.qp.solve(*args)

    def charged(kind, function):
        def wrapper(*args, **kwargs):
            clock.charge(kind)
            return function(*args, **kwargs)

        return wrapper

    monkeypatch.setattr(deadline_module, "time", types.SimpleNamespace(perf_counter=clock.perf_counter))
    monkeypatch.setattr(
        qp_module,
        "proxsuite",
        types.SimpleNamespace(
            proxqp=types.SimpleNamespace(
                dense=types.SimpleNamespace(QP=QP),
                InitialGuess=proxsuite.proxqp.InitialGuess,
                QPSolverOutput=proxsuite.proxqp.QPSolverOutput,
            )
        ),
    )
    linearisation = charged("linearisation", constraints_module.friction_rows)
    monkeypatch.setattr(constraints_module, "friction_rows", linearisation)
    monkeypatch.setattr(verification_module, "friction_margin", charged("check", verification_module.friction_margin))
    return clock


@pytest.mark.parametrize("limit", np.round(np.arange(0.005, 0.40, 0.0125), 4).tolist())
def test_no_qp_linearisation_or_check_starts_after_the_deadline(robot, endpoints, virtual_clock, limit):
    planner = TransportPlanner(robot, PlannerSettings(max_planning_time=limit))
    plan = planner.plan(TransportProblem(*endpoints, FOUR, FrictionModel.coulomb()))
    late = [(kind, start) for kind, start in virtual_clock.units if start > limit]
    assert not late, f"{len(late)} units of work started after the {limit} s deadline: {late[:5]}"
    assert plan.planning_time <= limit + max(UNIT_COST.values())  # within one QP
    if plan.success:  # anything found is verified, and flagged unless the search converged
        assert plan.time_optimal == ("time-optimal within" in plan.message)
        check_executed_motion(robot, plan, endpoints[0], FOUR, FrictionModel.coulomb())
    else:
        assert "before any feasible trajectory was found" in plan.message


def test_the_virtual_clock_lets_an_unhurried_plan_converge(robot, endpoints, virtual_clock, unlimited):
    # The same task with time enough: the instrumented planner finds what the plain one found.
    plan = TransportPlanner(robot, PlannerSettings(max_planning_time=100.0)).plan(
        TransportProblem(*endpoints, FOUR, FrictionModel.coulomb())
    )
    assert plan.success and plan.time_optimal
    # The same search; ProxSuite's QP counts vary by one now and then, so one bisection step of slack.
    assert plan.duration == pytest.approx(unlimited.duration, abs=32 * PlannerSettings().t_step_tolerance)
    assert sum(kind == "qp" for kind, _ in virtual_clock.units) >= plan.qp_solves  # qp_solves leaves out the polish


def test_a_requested_limit_is_capped_by_the_settings(robot, endpoints, virtual_clock):
    planner = TransportPlanner(robot, PlannerSettings(max_planning_time=0.1))
    for requested, expected in ((0.05, 0.05), (30.0, 0.1), (0.0, 0.1)):
        virtual_clock.now, virtual_clock.units[:] = 0.0, []
        plan = planner.plan(TransportProblem(*endpoints, FOUR, FrictionModel.coulomb(), max_planning_time=requested))
        assert expected - max(UNIT_COST.values()) < plan.planning_time <= expected + max(UNIT_COST.values())
    refused = planner.plan(TransportProblem(*endpoints, FOUR, FrictionModel.coulomb(), max_planning_time=math.nan))
    assert not refused.success and "max_planning_time" in refused.message
