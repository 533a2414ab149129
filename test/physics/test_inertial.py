"""The batched forward pass of physics.inertial (150 states and more) against Pinocchio state by state."""

import numpy as np
import pytest

from tray_transport.model.robot import TrayRobot
from tray_transport.physics.inertial import inertial_kinematics
from tray_transport.physics.tray_motion import tray_speeds

CENTROIDS = np.array([[0.0, 0.0, 0.025], [0.08, 0.0, 0.025], [0.0, -0.08, 0.025], [-0.05, 0.07, 0.04]])


@pytest.fixture(scope="module")
def robot():
    return TrayRobot()


@pytest.mark.parametrize("count", [150, 600])
def test_the_batched_pass_is_pinocchios_state_by_state(robot, count):
    rng = np.random.default_rng(count)
    q, qd, qdd = rng.normal(size=(3, count, 6)) * np.array([[1.0], [3.0], [10.0]])[:, :, None]
    batched = inertial_kinematics(robot, q, qd, qdd, CENTROIDS, derivatives=False)
    looped = [
        inertial_kinematics(robot, q[i : i + 1], qd[i : i + 1], qdd[i : i + 1], CENTROIDS, derivatives=False)
        for i in range(count)
    ]
    np.testing.assert_allclose(batched.acceleration, np.concatenate([k.acceleration for k in looped]), atol=1e-10)
    np.testing.assert_allclose(batched.velocity, np.concatenate([k.velocity for k in looped]), atol=1e-11)
    np.testing.assert_allclose(batched.normal, np.concatenate([k.normal for k in looped]), atol=1e-12)
    assert batched.acceleration.shape == (count, len(CENTROIDS), 3) and batched.normal.shape == (count, 3)


def test_tray_speeds_in_one_batch_are_pinocchios_point_velocity_state_by_state(robot):
    rng = np.random.default_rng(4)
    q = np.array([1.46, -2.49, -1.75, -0.48, -1.57, -3.03]) + rng.normal(0.0, 0.2, (50, 6))
    qd = rng.normal(0.0, 0.6, (50, 6))
    expected = [np.linalg.norm(robot.point_velocity(a, b)) for a, b in zip(q, qd)]
    np.testing.assert_allclose(tray_speeds(robot, q, qd), expected, rtol=1e-12, atol=1e-12)
