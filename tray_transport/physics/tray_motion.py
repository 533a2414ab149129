"""The tray's rigid motion at one instant, from the arm's joint state (Pinocchio).

What the slip detector and the tray physics need of the arm's motion: the tray's rotation, the
velocity and classical acceleration of its origin, and its angular velocity and acceleration,
all in Pinocchio's world frame (`base_link`). Units: m, s, rad.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import ArrayLike

from tray_transport.model.robot import TrayRobot
from tray_transport.physics.inertial import inertial_kinematics


@dataclasses.dataclass
class TrayMotionSample:
    """The tray's rigid motion at one instant, world frame: rotation, origin velocity and
    acceleration, angular velocity and acceleration."""

    rotation: np.ndarray  # (3, 3) tray axes in world
    velocity: np.ndarray  # (3,) m/s of the tray origin
    acceleration: np.ndarray  # (3,) m/s^2 of the tray origin (classical, without gravity)
    angular_velocity: np.ndarray  # (3,) rad/s
    angular_acceleration: np.ndarray  # (3,) rad/s^2


def robot_tray_motion(robot: TrayRobot, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike) -> TrayMotionSample:
    """The tray's rigid motion for the arm at joint state (q, qd, qdd), through Pinocchio.

    The same forward kinematics as the planner's inertial acceleration (world = base_link).
    """
    import pinocchio as pin

    model, data, frame = robot.model, robot.data, robot.tray_frame
    pin.forwardKinematics(model, data, np.asarray(q, float), np.asarray(qd, float), np.asarray(qdd, float))
    placement = pin.updateFramePlacement(model, data, frame)
    twist = pin.getFrameVelocity(model, data, frame, pin.LOCAL_WORLD_ALIGNED)
    classical = pin.getFrameClassicalAcceleration(model, data, frame, pin.LOCAL_WORLD_ALIGNED)
    spatial = pin.getFrameAcceleration(model, data, frame, pin.LOCAL_WORLD_ALIGNED)
    return TrayMotionSample(
        rotation=placement.rotation.copy(),
        velocity=twist.linear.copy(),
        acceleration=classical.linear.copy(),
        angular_velocity=twist.angular.copy(),
        angular_acceleration=spatial.angular.copy(),
    )


def specific_force_split(
    tray_normal: np.ndarray, acceleration: np.ndarray, gravity: float = 9.81
) -> tuple[float, float]:
    """(s, ||t||) in m/s^2: the specific force f = a - g at the tray origin split along the tray's outward
    normal (s = f . n) and across it (t = f - s n); `tray_normal` and the classical `acceleration` in one
    frame whose z is up (`base` or `base_link`).

    The demand ratio an object at the tray origin feels is ||t|| / (mu_s s): for a level tray (n = z, no
    vertical acceleration) ||a|| / (mu_s g), the paper's alpha of a collection line; for a tray tilted
    into its acceleration (the planner's transports) far less than ||a|| / (mu_s g).
    """
    normal = np.asarray(tray_normal, dtype=float)
    force = np.asarray(acceleration, dtype=float) + np.array([0.0, 0.0, gravity])
    s = float(force @ normal)
    return s, float(np.linalg.norm(force - s * normal))


def tray_speeds(robot: TrayRobot, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """The tray origin's speed (m/s) at each row of q, qd (N, 6; robot.joint_names order), in one batched call."""
    q, qd = np.atleast_2d(np.asarray(q, dtype=float)), np.atleast_2d(np.asarray(qd, dtype=float))
    kin = inertial_kinematics(robot, q, qd, np.zeros_like(qd), np.zeros((1, 3)), derivatives=False)
    return np.linalg.norm(kin.velocity[:, 0, :], axis=1)
