"""The friction and lift-off constraints and their Jacobians, computed in the tray's own axes.

The same quantities as physics.inertial.inertial_kinematics (with derivatives) followed by
physics.friction.friction_constraints, with fewer array operations: everything stays in the
tray frame, where the normal is e_z, so s = a_z and ||t||^2 = a_x^2 + a_y^2 need no rotation to
base_link. With R the tray rotation (base_link from tray), g_L = R' g the gravity in tray axes,
and Pinocchio's LOCAL frame velocity (v, w), spatial acceleration (a, alpha) and their analytic
partials, for a centroid c fixed in the tray frame:

    v_c   = v + w x c
    acc_c = a + alpha x c + w x v_c         (classical acceleration, tray axes)
    a_L   = acc_c - g_L                     (specific force in tray axes; a . n = a_L[2])

and d g_L / dq_k = g_L x w_k (w_k the k-th column of the LOCAL angular Jacobian). Norms and dot
products do not depend on the axes, so the cone function and its gradient are those of
physics.friction; the two agree to rounding (test/physics/test_tray_axes.py).

Shapes: N states, m objects; accelerations in m/s^2, Jacobians per rad, rad/s, rad/s^2.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from tray_transport.model.robot import TrayRobot
from tray_transport.physics.friction import FrictionModel, cone_function, inside_cone
from tray_transport.physics.inertial import cross, skew


@dataclasses.dataclass
class FrictionRows:
    """The cone function h and the normal acceleration s (N, m), m/s^2, and their Jacobians
    (N, m, 3, 6): with respect to q, qd and qdd stacked on axis 2."""

    cone: np.ndarray
    normal: np.ndarray
    cone_jacobian: np.ndarray
    normal_jacobian: np.ndarray


def _local_terms(robot: TrayRobot, q, qd, qdd, derivatives: bool):
    """Per state: R (N, 3, 3), the LOCAL velocity and spatial acceleration (N, 6), and with derivatives
    the (N, 4, 6, 6) partials d v / dq, d a / dq, d a / dqd and the Jacobian J (= d v / dqd = d a / dqdd)."""
    model, data, frame_id, local = robot.model, robot.data, robot.tray_frame, pin.LOCAL
    n_points = len(q)
    rotation = np.empty((n_points, 3, 3))
    velocity = np.empty((n_points, 6))
    acceleration = np.empty((n_points, 6))
    blocks = np.empty((n_points, 4, 6, 6)) if derivatives else None
    for i in range(n_points):
        if derivatives:
            pin.computeForwardKinematicsDerivatives(model, data, q[i], qd[i], qdd[i])
        else:
            pin.forwardKinematics(model, data, q[i], qd[i], qdd[i])
        rotation[i] = pin.updateFramePlacement(model, data, frame_id).rotation
        velocity[i] = pin.getFrameVelocity(model, data, frame_id, local).vector
        acceleration[i] = pin.getFrameAcceleration(model, data, frame_id, local).vector
        if derivatives:
            blocks[i] = pin.getFrameAccelerationDerivatives(model, data, frame_id, local)
    return rotation, velocity, acceleration, blocks


def _mu(mu_s, shape, model: FrictionModel | None, v_c: np.ndarray):
    """mu (N, m), and with a learned model also d mu / d speed and the speeds."""
    mu = np.broadcast_to(np.asarray(mu_s, dtype=float)[None, :], shape)
    if model is None or model.alpha is None:
        return mu, None, None
    speed = np.linalg.norm(v_c, axis=-1)
    alpha, dalpha = model.alpha(speed)
    return alpha * mu, dalpha * mu, speed


def friction_values(
    robot: TrayRobot,
    q: ArrayLike,
    qd: ArrayLike,
    qdd: ArrayLike,
    centroids: np.ndarray,
    mu_s: ArrayLike,
    model: FrictionModel | None,
) -> tuple[np.ndarray, np.ndarray]:
    """(cone function h, normal acceleration s), each (N, m) in m/s^2: the values only."""
    rotation, velocity, acceleration, _ = _local_terms(robot, q, qd, qdd, derivatives=False)
    g_local = np.einsum("nji,j->ni", rotation, robot.model.gravity.linear)
    w = velocity[:, None, 3:]
    v_c = velocity[:, None, :3] + cross(w, centroids[None])
    acc_c = acceleration[:, None, :3] + cross(acceleration[:, None, 3:], centroids[None]) + cross(w, v_c)
    a_local = acc_c - g_local[:, None, :]
    s = a_local[..., 2]
    mu, _, _ = _mu(mu_s, s.shape, model, v_c)
    return cone_function(s, a_local[..., 0] ** 2 + a_local[..., 1] ** 2, mu), s


def friction_rows(
    robot: TrayRobot,
    q: ArrayLike,
    qd: ArrayLike,
    qdd: ArrayLike,
    centroids: np.ndarray,
    mu_s: ArrayLike,
    model: FrictionModel | None,
) -> FrictionRows:
    """The cone and lift-off constraint values and their Jacobians at N states for m centroids (m, 3)."""
    rotation, velocity, acceleration, blocks = _local_terms(robot, q, qd, qdd, derivatives=True)
    c = centroids[None]  # (1, m, 3)
    skew_c = skew(centroids)  # (m, 3, 3)
    g_local = np.einsum("nji,j->ni", rotation, robot.model.gravity.linear)  # (N, 3)
    v_lin, w = velocity[:, None, :3], velocity[:, None, 3:]
    v_c = v_lin + cross(w, c)
    acc_c = acceleration[:, None, :3] + cross(acceleration[:, None, 3:], c) + cross(w, v_c)
    a_local = acc_c - g_local[:, None, :]  # (N, m, 3)

    # Partials of the linear parts at the centroid: lin - [c]x ang, for the four 6x6 blocks at once.
    linear = blocks[:, None, :, :3, :] - skew_c[None, :, None] @ blocks[:, None, :, 3:, :]  # (N, m, 4, 3, 6)
    dv_dq, da_dq, da_dqd, jac_c = linear[:, :, 0], linear[:, :, 1], linear[:, :, 2], linear[:, :, 3]
    angular_dq = blocks[:, None, 0, 3:, :]  # d w / dq (N, 1, 3, 6)
    jac_w = blocks[:, None, 3, 3:, :]  # d w / dqd
    skew_w, skew_vc = skew(w[:, 0])[:, None], skew(v_c)
    derivative = np.empty(a_local.shape[:2] + (3, 3, 6))  # (N, m, [q, qd, qdd], 3, 6)
    derivative[:, :, 0] = da_dq + skew_w @ dv_dq - skew_vc @ angular_dq - skew(g_local)[:, None] @ jac_w
    derivative[:, :, 1] = da_dqd + skew_w @ jac_c - skew_vc @ jac_w
    derivative[:, :, 2] = jac_c

    s = a_local[..., 2]
    tangential_sq = a_local[..., 0] ** 2 + a_local[..., 1] ** 2
    accel_sq = tangential_sq + s**2
    mu, dmu_dspeed, speed = _mu(mu_s, s.shape, model, v_c)
    ds = derivative[:, :, :, 2, :]  # (N, m, 3, 6)
    da2 = 2.0 * np.einsum("nmk,nmxkj->nmxj", a_local, derivative)

    # Partial derivatives of the cone function in s and |a|^2, piece by piece (as physics.friction).
    cone = cone_function(s, tangential_sq, mu)
    inside = inside_cone(s, tangential_sq, mu)
    s_safe = np.where(inside, s, 1.0)
    tangential = np.sqrt(tangential_sq)
    t_safe = np.where(inside, 1.0, np.maximum(tangential, 1e-12))
    dh_ds = np.where(inside, 0.5 * mu + accel_sq / (2.0 * mu * s_safe**2) + 1.0 / (2.0 * mu), mu + s / t_safe)
    dh_da2 = np.where(inside, -1.0 / (2.0 * mu * s_safe), -0.5 / t_safe)
    cone_jacobian = dh_ds[..., None, None] * ds + dh_da2[..., None, None] * da2
    if dmu_dspeed is not None:
        dh_dmu = np.where(inside, 0.5 * s_safe + tangential_sq / (2.0 * mu**2 * s_safe), s)
        unit_v = v_c / np.maximum(speed, 1e-12)[..., None]
        factor = (dh_dmu * dmu_dspeed)[..., None]
        cone_jacobian[:, :, 0] += factor * np.einsum("nmk,nmkj->nmj", unit_v, dv_dq)
        cone_jacobian[:, :, 1] += factor * np.einsum("nmk,nmkj->nmj", unit_v, jac_c)
    return FrictionRows(cone, s, cone_jacobian, ds)
