"""Closed-form forward and inverse kinematics of UR arms from their DH parameters.

Frames follow UR's DH table: the chain runs from `base` (the controller's Base frame) to
`tool0`. Every UR arm shares the twist pattern alpha = (pi/2, 0, 0, pi/2, -pi/2, 0) and
a1 = a4 = a5 = a6 = 0, which is what makes the closed form possible; the lengths come from
config (description.DH), so UR3/UR5/UR10 and their e-Series share this code.

The solver follows the geometric derivation for the UR family (e.g. R. S. Andersen,
"Kinematics of a UR5", Aalborg University, 2018): shoulder pan from the wrist-centre
position (2 branches), wrist 2 from the tool position (2), wrist 3 from the orientation,
elbow from the planar 2-link problem (2), shoulder lift and wrist 1 by back-substitution.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from tray_transport.model.description import DH

_UR_ALPHA = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)

# An argument of acos this far beyond [-1, 1] is rounding (a boundary pose); further is unreachable.
_ACOS_TOLERANCE = 1e-9
# |sin(q5)| below this is a wrist singularity: joints 4 and 6 turn about one axis.
WRIST_SINGULARITY_SIN = 1e-9


class UnreachablePose(ValueError):
    """No joint configuration reaches the requested pose (within the joint limits)."""


def check_ur_dh(dh: DH) -> None:
    """Raise ValueError unless the DH parameters have the UR family's structure."""
    if not np.allclose(dh.alpha, _UR_ALPHA, atol=1e-12):
        raise ValueError(f"UR closed-form IK needs alpha = {_UR_ALPHA}, got {dh.alpha}")
    if any(abs(dh.a[i]) > 0.0 for i in (0, 3, 4, 5)):
        raise ValueError("UR closed-form IK needs a1 = a4 = a5 = a6 = 0")


def dh_transform(a: float, d: float, alpha: float, theta: float) -> np.ndarray:
    """Standard DH link transform Rz(theta) Tz(d) Tx(a) Rx(alpha) as a 4x4 matrix."""
    ct, st = math.cos(theta), math.sin(theta)
    ca, sa = math.cos(alpha), math.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def forward(dh: DH, q: ArrayLike) -> np.ndarray:
    """Pose of tool0 in `base` (4x4) for joint angles q (rad)."""
    pose = np.eye(4)
    for i in range(6):
        pose = pose @ dh_transform(dh.a[i], dh.d[i], dh.alpha[i], q[i])
    return pose


def _safe_acos(x: float) -> float | None:
    if abs(x) > 1.0 + _ACOS_TOLERANCE:
        return None
    return math.acos(min(1.0, max(-1.0, x)))


def _inverse(pose: np.ndarray) -> np.ndarray:
    rotation_t = pose[:3, :3].T
    inv = np.eye(4)
    inv[:3, :3] = rotation_t
    inv[:3, 3] = -rotation_t @ pose[:3, 3]
    return inv


def _wrap(angle: float) -> float:
    return math.atan2(math.sin(angle), math.cos(angle))


def inverse_all(dh: DH, pose: np.ndarray, q6_at_singularity: float = 0.0) -> np.ndarray:
    """All closed-form solutions (k x 6, k <= 8, angles in (-pi, pi]) for tool0 at `pose` in `base`.

    At a wrist singularity (sin q5 = 0) joints 4 and 6 share an axis and only their sum is
    determined; q6 is then set to `q6_at_singularity` (the caller's seed) and q4 takes the rest.
    Returns an empty array when the pose is out of reach.
    """
    a2, a3 = dh.a[1], dh.a[2]
    d1, d4, d5, d6 = dh.d[0], dh.d[3], dh.d[4], dh.d[5]
    pose = np.asarray(pose, dtype=float)
    rotation, position = pose[:3, :3], pose[:3, 3]
    wrist_centre = position - d6 * rotation[:, 2]  # origin of DH frame 5, in base

    solutions = []
    radius = math.hypot(wrist_centre[0], wrist_centre[1])
    if radius < 1e-12:
        return np.empty((0, 6))
    phi = _safe_acos(d4 / radius)
    if phi is None:
        return np.empty((0, 6))
    psi = math.atan2(wrist_centre[1], wrist_centre[0])
    base_axes_in_tool = rotation.T  # columns: base x, y, z axes in tool0 coordinates
    for q1 in (psi + phi + math.pi / 2, psi - phi + math.pi / 2):
        s1, c1 = math.sin(q1), math.cos(q1)
        arc5 = _safe_acos((position[0] * s1 - position[1] * c1 - d4) / d6)
        if arc5 is None:
            continue
        for q5 in (arc5, -arc5):
            s5 = math.sin(q5)
            if abs(s5) < WRIST_SINGULARITY_SIN:
                q6 = q6_at_singularity
            else:
                x_y, y_y = base_axes_in_tool[1, 0], base_axes_in_tool[1, 1]
                x_x, y_x = base_axes_in_tool[0, 0], base_axes_in_tool[0, 1]
                q6 = math.atan2((-x_y * s1 + y_y * c1) / s5, (x_x * s1 - y_x * c1) / s5)
            t01 = dh_transform(dh.a[0], d1, dh.alpha[0], q1)
            t46 = dh_transform(dh.a[4], d5, dh.alpha[4], q5) @ dh_transform(dh.a[5], d6, dh.alpha[5], q6)
            t14 = _inverse(t01) @ pose @ _inverse(t46)
            # Origin of DH frame 3 in frame 1: joints 2 and 3 form a planar 2-link arm in it.
            p13 = t14 @ np.array([0.0, -d4, 0.0, 1.0])
            reach_sq = p13[0] ** 2 + p13[1] ** 2
            arc3 = _safe_acos((reach_sq - a2**2 - a3**2) / (2.0 * a2 * a3))
            if arc3 is None:
                continue
            for q3 in (arc3, -arc3) if arc3 > 0.0 else (arc3,):
                q2 = math.atan2(p13[1], p13[0]) - math.atan2(a3 * math.sin(q3), a2 + a3 * math.cos(q3))
                t13 = dh_transform(a2, dh.d[1], dh.alpha[1], q2) @ dh_transform(a3, dh.d[2], dh.alpha[2], q3)
                t34 = _inverse(t13) @ t14
                q4 = math.atan2(t34[1, 0], t34[0, 0])
                solutions.append([_wrap(q) for q in (q1, q2, q3, q4, q5, q6)])
    return np.array(solutions, dtype=float).reshape(-1, 6)


def nearest_within_limits(solutions: np.ndarray, seed: ArrayLike, lower: ArrayLike, upper: ArrayLike) -> np.ndarray:
    """Each solution moved by multiples of 2 pi per joint to lie nearest `seed` within limits.

    Returns the solutions that fit the limits (k x 6), sorted by distance from the seed.
    """
    seed = np.asarray(seed, dtype=float)
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    fitted = []
    for solution in solutions:
        # Nearest 2-pi representative to the seed, then pushed inside the limits if possible.
        turns = np.round((seed - solution) / (2 * math.pi))
        candidate = solution + 2 * math.pi * turns
        candidate = np.where(candidate > upper, candidate - 2 * math.pi, candidate)
        candidate = np.where(candidate < lower, candidate + 2 * math.pi, candidate)
        if np.all(candidate >= lower) and np.all(candidate <= upper):
            fitted.append(candidate)
    if not fitted:
        return np.empty((0, 6))
    fitted = np.array(fitted)
    order = np.argsort(np.linalg.norm(fitted - seed, axis=1), kind="stable")
    return fitted[order]
