"""The transport planner on the paper's task, checked as the controller would execute it."""

import math

import numpy as np
import pytest

from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import TrayRobot, level_tray_pose
from tray_transport.model.trajectory import sample, validate
from tray_transport.physics.friction import FrictionModel, friction_margin
from tray_transport.planning import TransportPlanner, TransportProblem

START, GOAL = (0.75, 0.30, 0.20), (0.15, 0.80, 0.20)
CUBE = TransportedObject("cube", (0.0, 0.0, 0.025), 0.21, 0.05, "PLA")
QUADRATIC_ALPHA = FrictionModel.learned("quadratic", lambda v: (1.0 - 0.3 * v**2, -0.6 * v))


@pytest.fixture(scope="module")
def robot():
    return TrayRobot()


@pytest.fixture(scope="module")
def planner(robot):
    return TransportPlanner(robot)


@pytest.fixture(scope="module")
def endpoints(robot):
    q_start = robot.ik_tray_nearest(level_tray_pose(START), seed=[0.55, -2.75, -1.07, -0.88, -1.57, -2.1])
    return q_start, robot.ik_tray_nearest(level_tray_pose(GOAL), seed=q_start)


@pytest.fixture(scope="module")
def coulomb_plan(planner, endpoints):
    return planner.plan(TransportProblem(*endpoints, [CUBE], FrictionModel.coulomb()))


def executed(robot, plan, q_start, rate=500.0):
    """The motion the joint trajectory controller executes: its quintic through the points."""
    trajectory = plan.trajectory(robot.joint_names).with_start_state(q_start)
    times = np.append(np.arange(0.0, trajectory.duration, 1.0 / rate), trajectory.duration)
    return trajectory, times, *sample(trajectory, times)


def check_executed_motion(robot, plan, q_start, objects, friction):
    trajectory, times, q, qd, qdd = executed(robot, plan, q_start)
    validate(trajectory, robot.joint_names, robot.lower, robot.upper, robot.velocity_limit)
    centroids = np.array([o.centroid for o in objects])
    margins, normals = friction_margin(robot, q, qd, qdd, centroids, [o.mu_s for o in objects], friction)
    assert margins.min() >= 0.0, f"friction margin {margins.min():.4f} m/s^2 at 500 Hz"
    assert normals.min() > 0.0, "an object lifts off"
    np.testing.assert_allclose(robot.tray_pose(q[-1]), level_tray_pose(GOAL), atol=1e-6)
    np.testing.assert_allclose(qd[-1], 0.0, atol=1e-9)
    return q, margins


def test_coulomb_plan_is_safe_as_executed_at_500_hz(robot, coulomb_plan, endpoints):
    assert coulomb_plan.success, coulomb_plan.message
    check_executed_motion(robot, coulomb_plan, endpoints[0], [CUBE], FrictionModel.coulomb())
    assert coulomb_plan.min_friction_margin >= 0.0
    assert coulomb_plan.duration == pytest.approx(32 * coulomb_plan.t_step)


def test_controller_quintic_reproduces_the_planned_piecewise_cubic(robot, planner, coulomb_plan, endpoints):
    _, times, q, qd, qdd = executed(robot, coulomb_plan, endpoints[0])
    u = coulomb_plan.accelerations[1:-1]
    _, q_model, qd_model, qdd_model = planner.sample(endpoints[0], u, coulomb_plan.t_step, 500.0)
    # Equal but for the last point, which is snapped to rest at the goal exactly (the QP
    # meets the goal to its tolerance, 1e-5).
    np.testing.assert_allclose(q, q_model, atol=1e-9)
    np.testing.assert_allclose(qd, qd_model, atol=1e-6)
    np.testing.assert_allclose(qdd, qdd_model, atol=1e-4)


def test_coulomb_motion_beats_any_level_tray_motion_by_tilting(robot, coulomb_plan, endpoints):
    q, _ = check_executed_motion(robot, coulomb_plan, endpoints[0], [CUBE], FrictionModel.coulomb())[0:2]
    tilt = [math.degrees(math.acos(min(1.0, robot.tray_normal(qi)[2]))) for qi in q]
    assert max(tilt) > 5.0
    distance = np.linalg.norm(np.subtract(GOAL, START))
    level_bound = 2.0 * math.sqrt(distance / (0.21 * 9.81))  # bang-bang at mu_s g, straight line
    assert coulomb_plan.duration < level_bound


def test_no_constraint_is_faster_and_lets_the_cube_slide(robot, planner, coulomb_plan, endpoints):
    free = planner.plan(TransportProblem(*endpoints, [CUBE], None))
    assert free.success
    assert free.duration < coulomb_plan.duration
    assert free.min_friction_margin < 0.0  # the Coulomb margin of the unconstrained motion


def test_learned_alpha_below_one_is_slower_than_coulomb(robot, planner, coulomb_plan, endpoints):
    learned = planner.plan(TransportProblem(*endpoints, [CUBE], QUADRATIC_ALPHA))
    assert learned.success, learned.message
    assert learned.duration > coulomb_plan.duration
    check_executed_motion(robot, learned, endpoints[0], [CUBE], QUADRATIC_ALPHA)


def test_four_objects_with_the_papers_friction_coefficients(robot, planner, endpoints):
    angles = np.arange(4) * math.pi / 2
    objects = [
        TransportedObject(f"object{i}", (0.08 * math.cos(a), 0.08 * math.sin(a), 0.02), mu_s)
        for i, (a, mu_s) in enumerate(zip(angles, (0.17, 0.18, 0.21, 0.30)))
    ]
    plan = planner.plan(TransportProblem(*endpoints, objects, FrictionModel.coulomb()))
    assert plan.success, plan.message
    check_executed_motion(robot, plan, endpoints[0], objects, FrictionModel.coulomb())
    single = planner.plan(
        TransportProblem(*endpoints, [TransportedObject("glass", (0.0, 0.0, 0.02), 0.17)], FrictionModel.coulomb())
    )
    assert plan.duration >= single.duration - 2e-3  # more constraints cannot make it faster


def test_fixed_duration_request_returns_that_duration(robot, planner, endpoints):
    plan = planner.plan(TransportProblem(*endpoints, [CUBE], FrictionModel.coulomb(), duration=1.3))
    assert plan.success, plan.message
    assert plan.duration == pytest.approx(1.3, abs=1e-6)
    check_executed_motion(robot, plan, endpoints[0], [CUBE], FrictionModel.coulomb())


def test_fixed_duration_just_above_the_fastest_is_found(robot, planner, endpoints):
    # The AS ablations ask for durations a few per cent above the Coulomb optimum, where one
    # SQP from the initial guess finds no feasible point: the search shrinks to it instead.
    fastest = planner.plan(TransportProblem(*endpoints, [CUBE], FrictionModel.coulomb()))
    requested = fastest.duration * 1.017
    plan = planner.plan(TransportProblem(*endpoints, [CUBE], FrictionModel.coulomb(), duration=requested))
    assert plan.success, plan.message
    assert plan.duration == pytest.approx(requested, abs=1e-6)
    check_executed_motion(robot, plan, endpoints[0], [CUBE], FrictionModel.coulomb())


def test_impossible_duration_and_bad_states_fail_clearly(planner, endpoints):
    too_short = planner.plan(TransportProblem(*endpoints, [CUBE], FrictionModel.coulomb(), duration=0.3))
    assert not too_short.success and "0.3000 s" in too_short.message
    outside = planner.plan(TransportProblem(endpoints[0] + [0, 0, 5.0, 0, 0, 0], endpoints[1], [CUBE]))
    assert not outside.success and "joint limits" in outside.message
    negative = planner.plan(TransportProblem(*endpoints, [CUBE], duration=-1.0))
    assert not negative.success and "duration" in negative.message
