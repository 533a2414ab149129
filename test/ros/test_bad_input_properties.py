"""Property-based bad input for the request and trajectory checks: a clear error, never a crash.

Examples are derandomised so that every run (CI included) checks the same 300 cases.
"""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from tray_transport.model.description import UR_JOINT_NAMES
from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import TrayRobot
from tray_transport.model.trajectory import TrajectoryRejected, validate
from tray_transport.planning.request import (
    QUATERNION_TOLERANCE,
    RequestError,
    TransportRequest,
    build_problem,
    pose_from_position_quaternion,
)
from tray_transport.ros.conversions import seconds_to_duration, trajectory_from_msg

ROBOT = TrayRobot()
SEED = np.array([0.55, -2.75, -1.07, -0.88, -1.57, -2.1])
floats = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-2.0, 2.0))
positions = st.tuples(floats, floats, floats)
reachable = st.tuples(st.floats(0.0, 0.6), st.floats(0.4, 0.9), st.floats(0.0, 0.4))
raw_quaternions = st.tuples(floats, floats, floats, floats)
unit_quaternions = (
    st.tuples(*[st.floats(-1.0, 1.0)] * 4)
    .filter(lambda q: np.linalg.norm(q) > 0.1)
    .map(lambda q: tuple(np.asarray(q) / np.linalg.norm(q)))
)
level = st.just((0.0, 0.0, 0.0, 1.0))
objects = st.builds(
    TransportedObject,
    name=st.text(max_size=4),
    centroid=st.one_of(positions, st.tuples(st.floats(-0.1, 0.1), st.floats(-0.1, 0.1), st.floats(0.0, 0.05))),
    mu_s=st.one_of(floats, st.floats(0.05, 1.0)),
    mass=st.one_of(floats, st.floats(0.01, 1.0)),
)


@settings(max_examples=300, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(
    goal=st.one_of(positions, reachable),
    goal_q=st.one_of(raw_quaternions, unit_quaternions, level),
    frame=st.sampled_from(["base", "base_link", "world", "", "tool0"]),
    items=st.lists(objects, max_size=5),
    model=st.sampled_from(["none", "coulomb", "learned", "velvet", ""]),
    duration=floats,
)
def test_any_request_is_planned_or_refused_with_a_reason(goal, goal_q, frame, items, model, duration):
    try:
        pose = pose_from_position_quaternion(goal, goal_q, "goal")
        request = TransportRequest(pose, frame, items, model, duration, start_pose=None)
        problem = build_problem(request, ROBOT, SEED, SEED, {}, None)
    except RequestError as error:
        assert str(error)
        return
    # What passed the checks is plannable input: finite, in the limits, on the tray.
    assert np.all(np.isfinite(problem.q_goal)) and math.isfinite(problem.duration) and problem.duration >= 0
    for obj in problem.objects:
        assert 0 < obj.mu_s <= 2 and obj.mass > 0 and math.hypot(*obj.centroid[:2]) <= ROBOT.tray_radius


def test_a_valid_request_passes_the_checks():
    pose = pose_from_position_quaternion((0.15, 0.80, 0.20), (0.0, 0.0, 0.0, 1.0), "goal")
    cube = TransportedObject("cube", (0.01, -0.02, 0.025), 0.21, 0.05)
    problem = build_problem(TransportRequest(pose, "base", [cube], "coulomb", 0.0), ROBOT, SEED, SEED, {}, None)
    np.testing.assert_allclose(ROBOT.tray_pose(problem.q_goal), pose, atol=1e-9)


def test_thousands_of_objects_are_refused():
    many = [TransportedObject(f"o{i}", (0.0, 0.0, 0.01), 0.3) for i in range(2000)]
    request = TransportRequest(np.eye(4), "base", many, "coulomb")
    try:
        build_problem(request, ROBOT, SEED, SEED, {}, None)
    except RequestError as error:
        assert "at most" in str(error)
    else:
        raise AssertionError("2000 objects were accepted")


names = st.lists(st.sampled_from(list(UR_JOINT_NAMES) + ["elbow", ""]), min_size=0, max_size=7)
values = st.lists(floats, min_size=0, max_size=7)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(
    joint_names=names,
    points=st.lists(st.tuples(values, values, values, st.one_of(st.floats(-1.0, 5.0), st.just(math.nan))), max_size=5),
)
def test_any_joint_trajectory_is_accepted_or_rejected_with_a_reason(joint_names, points):
    msg = JointTrajectory(joint_names=joint_names)
    for p, v, a, t in points:
        point = JointTrajectoryPoint(positions=p, velocities=v, accelerations=a)
        if math.isfinite(t) and t >= 0:
            point.time_from_start = seconds_to_duration(t)
        msg.points.append(point)
    try:
        trajectory = trajectory_from_msg(msg)
        validate(trajectory, UR_JOINT_NAMES, ROBOT.lower, ROBOT.upper, ROBOT.velocity_limit)
    except TrajectoryRejected as error:
        assert str(error)


@pytest.mark.parametrize("norm_error", [0.99e-4, -0.99e-4, 1.01e-4, -1.01e-4, 1e-3, -1e-3])
def test_a_quaternion_is_refused_exactly_when_its_norm_is_off_by_more_than_the_tolerance(norm_error):
    unit = np.array([0.1, -0.2, 0.3, 0.9]) / np.linalg.norm([0.1, -0.2, 0.3, 0.9])
    quaternion = unit * (1.0 + norm_error)
    if abs(norm_error) > QUATERNION_TOLERANCE:
        with pytest.raises(RequestError, match=r"it must be a unit quaternion \(\| \|q\| - 1 \| <= 0.0001\)"):
            pose_from_position_quaternion((0.1, 0.6, 0.2), quaternion, "goal")
    else:  # accepted and normalised: the rotation of the unit quaternion
        pose = pose_from_position_quaternion((0.1, 0.6, 0.2), quaternion, "goal")
        np.testing.assert_allclose(pose, pose_from_position_quaternion((0.1, 0.6, 0.2), unit, "goal"), atol=1e-12)
        np.testing.assert_allclose(pose[:3, :3] @ pose[:3, :3].T, np.eye(3), atol=1e-12)


def test_a_quaternion_written_with_four_decimals_is_accepted():
    pose_from_position_quaternion((0.1, 0.6, 0.2), (0.0, 0.0, 0.7071, 0.7071), "goal")  # norm 0.99999
