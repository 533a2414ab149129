"""The SQP's rows at one t_step: the linearised friction rows against finite differences of their values."""

import numpy as np
import pytest

from planning.test_planner import GOAL, START
from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import TrayRobot, level_tray_pose
from tray_transport.physics.friction import FrictionModel
from tray_transport.planning import PlannerSettings, TransportProblem
from tray_transport.planning.constraints import ONE_SIDED, StepConstraints
from tray_transport.planning.time_search import minimum_jerk_guess

OBJECTS = [
    TransportedObject("cube", (0.0, 0.0, 0.025), 0.21),
    TransportedObject("glass", (0.06, -0.03, 0.04), 0.17),
]
ALPHA = FrictionModel.learned("quadratic", lambda v: (1.0 - 0.3 * v**2, -0.6 * v))


@pytest.fixture(scope="module")
def endpoints():
    robot = TrayRobot()
    q_start = robot.ik_tray_nearest(level_tray_pose(START), seed=[0.55, -2.75, -1.07, -0.88, -1.57, -2.1])
    return robot, q_start, robot.ik_tray_nearest(level_tray_pose(GOAL), seed=q_start)


@pytest.mark.parametrize("friction", [FrictionModel.coulomb(), ALPHA], ids=["coulomb", "learned"])
def test_the_friction_rows_are_the_derivative_of_the_values(endpoints, friction):
    robot, q_start, q_goal = endpoints
    settings, t_step = PlannerSettings(), 0.035
    constraints = StepConstraints(
        robot, settings, TransportProblem(q_start, q_goal, OBJECTS, friction), q_start, q_goal, t_step
    )
    constraints.set_points([3.3, 17.71])
    u = minimum_jerk_guess(settings.horizon, q_start, q_goal, t_step)
    rows = constraints.rows(u)
    n_linear, n_u = len(constraints.linear_low), constraints.n_u
    cone, normal = constraints.values(u)
    rng = np.random.default_rng(5)
    direction = rng.normal(size=u.shape)
    h = 1e-6
    cone_plus, normal_plus = constraints.values(u + h * direction)
    cone_minus, normal_minus = constraints.values(u - h * direction)
    numeric = np.concatenate([(cone_plus - cone_minus).ravel(), (normal_plus - normal_minus).ravel()]) / (2 * h)
    analytic = rows.matrix[n_linear:-1, :n_u] @ (direction.ravel() / constraints.scale)
    np.testing.assert_allclose(analytic, numeric, rtol=1e-5, atol=1e-6 * np.abs(numeric).max())
    # Row bounds: value + J (w' - w) >= target, i.e. low = target - value + J w; sigma relaxes each row.
    w = u.ravel() / constraints.scale
    activity = rows.matrix[n_linear:-1, :n_u] @ w
    targets = np.concatenate(
        [np.full(cone.size, settings.friction_buffer), np.full(normal.size, settings.lift_off_epsilon)]
    )
    np.testing.assert_allclose(
        activity - rows.low[n_linear:-1], np.concatenate([cone.ravel(), normal.ravel()]) - targets, atol=1e-9
    )
    assert np.all(rows.matrix[n_linear:, n_u] == 1.0) and np.all(
        rows.high[n_linear:] == rows.low[n_linear:] + ONE_SIDED
    )
    assert len(cone) == len(constraints.points) == 31 + 32 + 2


def on_goal(constraints: StepConstraints, u: np.ndarray) -> np.ndarray:
    """u moved (least squares) onto the goal and rest rows."""
    rows = constraints.equality[:, : constraints.n_u] / constraints.scale
    correction = np.linalg.lstsq(rows, constraints.equality_rhs - rows @ u.ravel(), rcond=None)[0]
    return u + correction.reshape(u.shape)


def test_the_joint_rows_hold_exactly_when_the_limits_do(endpoints):
    robot, q_start, q_goal = endpoints
    settings = PlannerSettings()
    problem = TransportProblem(q_start, q_goal, [], None)
    slow = StepConstraints(robot, settings, problem, q_start, q_goal, 0.2)
    slow.set_points([])
    guess = minimum_jerk_guess(32, q_start, q_goal, 0.2)
    assert slow.values(guess) is None
    # The minimum-jerk accelerations at the waypoints miss the goal of the piecewise cubic a little.
    assert not slow.meets_joint_rows(guess) and slow.meets_joint_rows(on_goal(slow, guess))
    # The same path in a twentieth of the time: the velocities and accelerations break their rows.
    fast = StepConstraints(robot, settings, problem, q_start, q_goal, 0.01)
    fast.set_points([])
    fast_guess = on_goal(fast, minimum_jerk_guess(32, q_start, q_goal, 0.01))
    _, qd, qdd = fast.states(fast_guess)
    assert np.abs(qd).max() > robot.velocity_limit.max() or np.abs(qdd).max() > settings.acceleration_limit
    assert not fast.meets_joint_rows(fast_guess)
