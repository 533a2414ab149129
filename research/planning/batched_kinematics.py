"""friction._batched_values with the arrays laid out component-major: every operation is on contiguous (N,) rows.

Same forward pass in base_link axes (joint origins, rotations, angular velocity and acceleration,
velocity and acceleration of the origins, then of every centroid), for serial chains of z-axis
revolute joints. Vectors are (3, N), rotations (3, 3, N); constant placement rotations and
translations are applied entry by entry, skipping exact zeros (the UR placements are signed
permutations along one axis). Returns the same InertialKinematics as friction._batched_values.
"""

from __future__ import annotations

import numpy as np

from tray_transport.friction import InertialKinematics, _is_serial_z_chain


def supported(robot) -> bool:
    return _is_serial_z_chain(robot.model)


def _cross(a, b):
    return np.stack([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _rotate(rotation, vector):
    """rotation (3, 3, N) times a constant vector (3,), zeros skipped: (3, N)."""
    out = None
    for k in range(3):
        if vector[k] != 0.0:
            term = rotation[:, k] * vector[k]
            out = term if out is None else out + term
    return np.zeros(rotation.shape[::2]) if out is None else out


def _times_constant(rotation, constant):
    """rotation (3, 3, N) @ constant (3, 3), zeros skipped: (3, 3, N)."""
    out = np.empty_like(rotation)
    for column in range(3):
        out[:, column] = _rotate(rotation, constant[:, column])
    return out


def batched_values(robot, q, qd, qdd, centroids) -> InertialKinematics:
    model = robot.model
    n_points = q.shape[0]
    q_t, qd_t, qdd_t = q.T, qd.T, qdd.T
    rotation = np.zeros((3, 3, n_points))
    rotation[0, 0] = rotation[1, 1] = rotation[2, 2] = 1.0
    omega, alpha, velocity, acceleration = (np.zeros((3, n_points)) for _ in range(4))
    for j in range(1, model.njoints):
        placement = model.jointPlacements[j]
        lever = _rotate(rotation, placement.translation)
        omega_lever = _cross(omega, lever)
        acceleration = acceleration + _cross(alpha, lever) + _cross(omega, omega_lever)
        velocity = velocity + omega_lever
        fixed = _times_constant(rotation, placement.rotation)
        cos, sin = np.cos(q_t[j - 1]), np.sin(q_t[j - 1])
        rotation = np.empty_like(fixed)
        rotation[:, 0] = cos * fixed[:, 0] + sin * fixed[:, 1]
        rotation[:, 1] = cos * fixed[:, 1] - sin * fixed[:, 0]
        rotation[:, 2] = axis = fixed[:, 2]
        spin = axis * qd_t[j - 1]
        alpha = alpha + axis * qdd_t[j - 1] + _cross(omega, spin)
        omega = omega + spin
    tray = model.frames[robot.tray_frame].placement
    tray_rotation = _times_constant(rotation, tray.rotation)
    tray_offset = _rotate(rotation, tray.translation)
    # Last joint's origin -> each centroid: (3, m, N).
    lever = tray_offset[:, None, :] + np.einsum("ijn,mj->imn", tray_rotation, centroids)
    omega, alpha = omega[:, None, :], alpha[:, None, :]
    omega_lever = _cross(omega, lever)
    point_velocity = velocity[:, None, :] + omega_lever
    point_acceleration = acceleration[:, None, :] + _cross(alpha, lever) + _cross(omega, omega_lever)
    return InertialKinematics(
        acceleration=np.moveaxis(point_acceleration, 0, -1).transpose(1, 0, 2) - model.gravity.linear,
        velocity=np.moveaxis(point_velocity, 0, -1).transpose(1, 0, 2),
        normal=tray_rotation[:, 2].T.copy(),
    )
