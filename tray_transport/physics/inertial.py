"""Inertial acceleration at the objects on the tray, with its derivatives.

For an object whose centroid c sits fixed on the tray, the tray must supply the specific
force a = (classical acceleration of c) - g: Euler, Coriolis and centrifugal terms included,
computed with Pinocchio's forward kinematics (the RNEA's forward pass) and its analytic
derivative algorithms. physics.friction turns it into the friction constraints.

All vectors here are in Pinocchio's world frame, `base_link`. Arrays are vectorised over N
waypoints and m objects.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin

from tray_transport.model.robot import TrayRobot


@dataclasses.dataclass
class InertialKinematics:
    """The inertial acceleration at each object and what the constraints need beside it.

    Shapes: N waypoints, m objects; derivative blocks end in the 6 joint coordinates.
    """

    acceleration: np.ndarray  # (N, m, 3) a = classical acceleration of the centroid - g, m/s^2
    velocity: np.ndarray  # (N, m, 3) linear velocity of the centroid, m/s
    normal: np.ndarray  # (N, 3) tray outward normal
    da_dq: np.ndarray | None = None  # (N, m, 3, 6)
    da_dqd: np.ndarray | None = None
    da_dqdd: np.ndarray | None = None
    dv_dq: np.ndarray | None = None  # (N, m, 3, 6)
    dv_dqd: np.ndarray | None = None
    dn_dq: np.ndarray | None = None  # (N, 3, 6)


def skew(w: np.ndarray) -> np.ndarray:
    """Skew matrices [w]x for vectors w of shape (..., 3): [w]x @ u = w x u."""
    out = np.zeros(w.shape + (3,))
    out[..., 0, 1], out[..., 0, 2] = -w[..., 2], w[..., 1]
    out[..., 1, 0], out[..., 1, 2] = w[..., 2], -w[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -w[..., 1], w[..., 0]
    return out


_BATCHED_MIN_POINTS = 150  # below this the per-point Pinocchio loop is faster (0.3 ms at 63 points)


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis (3), broadcast; cheaper than np.cross on small arrays."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def _is_serial_z_chain(model) -> bool:
    """Whether every joint turns about its own z axis and follows the previous one (the UR arm)."""
    return all(
        model.joints[j].shortname() == "JointModelRZ" and model.parents[j] == j - 1 for j in range(1, model.njoints)
    )


def _cross_columns(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for component-major arrays (3, ...)."""
    return np.stack([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _rotate(rotation: np.ndarray, vector: np.ndarray) -> np.ndarray:
    """rotation (3, 3, N) times a constant vector (3,), its zero entries skipped: (3, N)."""
    out = None
    for k in range(3):
        if vector[k] != 0.0:
            term = rotation[:, k] * vector[k]
            out = term if out is None else out + term
    return np.zeros(rotation.shape[::2]) if out is None else out


def _times_constant(rotation: np.ndarray, constant: np.ndarray) -> np.ndarray:
    """rotation (3, 3, N) @ constant (3, 3), zero entries skipped: (3, 3, N)."""
    out = np.empty_like(rotation)
    for column in range(3):
        out[:, column] = _rotate(rotation, constant[:, column])
    return out


def _batched_values(robot: TrayRobot, q, qd, qdd, centroids) -> InertialKinematics:
    """inertial_kinematics without derivatives, all N states at once (serial z-axis chains only).

    The forward pass in base_link axes with classical quantities: for each joint, its origin,
    rotation, angular velocity and acceleration, and the velocity and acceleration of its origin;
    then those of every centroid. Arrays are component-major (vectors (3, N), rotations
    (3, 3, N)), so every operation runs on contiguous rows of N, and constant placements are
    applied entry by entry, skipping exact zeros (the UR placements are signed permutations).
    """
    model = robot.model
    n_points = q.shape[0]
    q_t, qd_t, qdd_t = q.T, qd.T, qdd.T
    rotation = np.zeros((3, 3, n_points))
    rotation[0, 0] = rotation[1, 1] = rotation[2, 2] = 1.0
    omega, alpha, velocity, acceleration = (np.zeros((3, n_points)) for _ in range(4))
    for j in range(1, model.njoints):
        placement = model.jointPlacements[j]
        lever = _rotate(rotation, placement.translation)  # parent joint origin -> this joint's origin
        omega_lever = _cross_columns(omega, lever)
        acceleration = acceleration + _cross_columns(alpha, lever) + _cross_columns(omega, omega_lever)
        velocity = velocity + omega_lever
        fixed = _times_constant(rotation, placement.rotation)
        cos, sin = np.cos(q_t[j - 1]), np.sin(q_t[j - 1])
        rotation = np.empty_like(fixed)
        rotation[:, 0] = cos * fixed[:, 0] + sin * fixed[:, 1]
        rotation[:, 1] = cos * fixed[:, 1] - sin * fixed[:, 0]
        rotation[:, 2] = axis = fixed[:, 2]
        spin = axis * qd_t[j - 1]
        alpha = alpha + axis * qdd_t[j - 1] + _cross_columns(omega, spin)
        omega = omega + spin
    tray = model.frames[robot.tray_frame].placement
    tray_rotation = _times_constant(rotation, tray.rotation)
    tray_offset = _rotate(rotation, tray.translation)
    # Last joint's origin -> each centroid: (3, m, N).
    lever = tray_offset[:, None, :] + np.einsum("ijn,mj->imn", tray_rotation, centroids)
    omega, alpha = omega[:, None, :], alpha[:, None, :]
    omega_lever = _cross_columns(omega, lever)
    point_velocity = velocity[:, None, :] + omega_lever
    point_acceleration = acceleration[:, None, :] + _cross_columns(alpha, lever) + _cross_columns(omega, omega_lever)
    return InertialKinematics(
        acceleration=np.moveaxis(point_acceleration, 0, -1).transpose(1, 0, 2) - model.gravity.linear,
        velocity=np.moveaxis(point_velocity, 0, -1).transpose(1, 0, 2),
        normal=tray_rotation[:, 2].T.copy(),
    )


def inertial_kinematics(
    robot: TrayRobot,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    centroids: np.ndarray,
    derivatives: bool = True,
) -> InertialKinematics:
    """Inertial acceleration, velocity and tray normal at N joint states for m centroids.

    q, qd, qdd: (N, 6) in rad, rad/s, rad/s^2. centroids: (m, 3) in the tray frame, m.
    With `derivatives`, also their Jacobians from Pinocchio's analytic derivatives.
    """
    model, data = robot.model, robot.data
    q, qd, qdd = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (q, qd, qdd))
    centroids = np.atleast_2d(np.asarray(centroids, dtype=float))
    n_points, n_objects = q.shape[0], centroids.shape[0]
    if not derivatives and n_points >= _BATCHED_MIN_POINTS and _is_serial_z_chain(model):
        return _batched_values(robot, q, qd, qdd, centroids)
    frame_id = robot.tray_frame
    local = pin.LOCAL

    # Pinocchio gives the tray frame's spatial velocity, acceleration and their analytic
    # derivatives in the tray's LOCAL axes, where they are plain partial derivatives. A
    # centroid c fixed in those axes moves with the motion transform X_c = [[I, -[c]x], [0, I]]
    # (v_c = v + w x c, likewise for the spatial acceleration), applied to all of them at once.
    # Local vectors u are then turned into base_link axes by the tray rotation R, with
    # d(R u)/dq_k = R du/dq_k + w_k x (R u).
    n_rows = (n_points, 6)
    velocity6 = np.empty(n_rows)
    spatial_acc6 = np.empty(n_rows)
    rotation = np.empty((n_points, 3, 3))
    if derivatives:
        dv_dq6, da_dq6, da_dqd6, jac6 = (np.empty((n_points, 6, 6)) for _ in range(4))
    for i in range(n_points):
        if derivatives:
            pin.computeForwardKinematicsDerivatives(model, data, q[i], qd[i], qdd[i])
        else:
            pin.forwardKinematics(model, data, q[i], qd[i], qdd[i])
        rotation[i] = pin.updateFramePlacement(model, data, frame_id).rotation
        velocity6[i] = pin.getFrameVelocity(model, data, frame_id, local).vector
        spatial_acc6[i] = pin.getFrameAcceleration(model, data, frame_id, local).vector
        if derivatives:
            dv_dq6[i], da_dq6[i], da_dqd6[i], jac6[i] = pin.getFrameAccelerationDerivatives(
                model, data, frame_id, local
            )

    shift = np.tile(np.eye(6), (n_objects, 1, 1))
    shift[:, :3, 3:] = -skew(centroids)

    def at_centroids(rows: np.ndarray) -> np.ndarray:
        """(N, 6[, 6]) tray-frame quantities -> (N, m, 6[, 6]) at every centroid."""
        if rows.ndim == 2:
            return np.einsum("mij,nj->nmi", shift, rows)
        return np.einsum("mij,njk->nmik", shift, rows)

    velocity6 = at_centroids(velocity6)
    spatial_acc6 = at_centroids(spatial_acc6)
    if derivatives:
        dv_dq6, da_dq6, da_dqd6, jac6 = (at_centroids(x) for x in (dv_dq6, da_dq6, da_dqd6, jac6))

    rot = rotation[:, None]  # (N, 1, 3, 3), broadcast over objects
    v_local, w_local = velocity6[..., :3], velocity6[..., 3:]
    # Classical acceleration of the point (local axes): spatial linear acceleration + w x v.
    acc_local = spatial_acc6[..., :3] + np.cross(w_local, v_local)
    velocity = (rot @ v_local[..., None])[..., 0]
    acc_world = (rot @ acc_local[..., None])[..., 0]
    kin = InertialKinematics(
        acceleration=acc_world - model.gravity.linear,
        velocity=velocity,
        normal=rotation[:, :, 2].copy(),
    )
    if not derivatives:
        return kin

    skew_w, skew_v = skew(w_local), skew(v_local)
    jac_v, jac_w = jac6[..., :3, :], jac6[..., 3:, :]
    jac_w_world = rot @ jac_w[:, :1]  # (N, 1, 3, 6): angular Jacobian in base_link axes
    dacc_local_dq = da_dq6[..., :3, :] + skew_w @ dv_dq6[..., :3, :] - skew_v @ dv_dq6[..., 3:, :]
    dacc_local_dqd = da_dqd6[..., :3, :] + skew_w @ jac_v - skew_v @ jac_w
    kin.da_dq = rot @ dacc_local_dq - skew(acc_world) @ jac_w_world
    kin.da_dqd = rot @ dacc_local_dqd
    kin.da_dqdd = rot @ jac_v
    kin.dv_dq = rot @ dv_dq6[..., :3, :] - skew(velocity) @ jac_w_world
    kin.dv_dqd = kin.da_dqdd.copy()
    # dn/dq_k = w_k x n with w_k the k-th angular Jacobian column (same for every point).
    kin.dn_dq = -skew(kin.normal) @ jac_w_world[:, 0]
    return kin
