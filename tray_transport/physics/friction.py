"""Inertial acceleration at the objects on the tray, and the friction constraints on it.

For an object whose centroid c sits fixed on the tray, the tray must supply the specific
force a = (classical acceleration of c) - g: Euler, Coriolis and centrifugal terms included,
computed with Pinocchio's forward kinematics (the RNEA's forward pass) and its analytic
derivative algorithms. With n the tray's outward normal, the object stays put while

    mu (a . n) >= || a - (a . n) n ||          (Coulomb cone, Paper Eq. 1)
    a . n >= eps                               (it stays pressed on the tray)

with mu = mu_s (Coulomb) or mu = alpha(||v||) mu_s (learned; v the tray velocity at c).

The cone is imposed exactly and smoothly through the cone function (m/s^2)

    c = ((mu s)^2 - ||t||^2) / (2 mu s)   inside the cone (||t|| <= mu s),
    c = mu s - ||t||                      outside it,      s = a . n,  t = a - s n.

Both pieces vanish on the cone's surface with the same gradient, so c is continuously
differentiable; it has exactly the cone's zero set (no inscribed pyramid, no outer
approximation); it is smooth where t = 0 (a tray at rest), where the exact margin
mu s - ||t|| has a kink; and outside the cone it is the exact margin, which grows linearly
with the violation (the inner piece alone blows up as s -> 0). The exact margin is
reported alongside as `margin`.

All vectors here are in Pinocchio's world frame, `base_link`; norms and dot products do not
depend on it. Arrays are vectorised over N waypoints and m objects.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable, Protocol

import numpy as np
import pinocchio as pin

from tray_transport.robot import TrayRobot

STANDARD_GRAVITY = 9.81  # m/s^2, as in the Pinocchio model and the paper
LIFT_OFF_EPSILON = 0.5  # m/s^2, default lower bound on a . n (the object stays pressed)


@dataclasses.dataclass(frozen=True)
class TransportedObject:
    """An object on the tray: centroid in the `tray` frame (m), mass (kg), static friction."""

    name: str
    centroid: tuple[float, float, float]
    mu_s: float
    mass: float = 0.1
    material: str = ""


class FrictionScale(Protocol):
    """alpha(speed) and d alpha / d speed for speeds in m/s (any array shape)."""

    def __call__(self, speed: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...


@dataclasses.dataclass(frozen=True)
class FrictionModel:
    """mu = alpha(||v||) mu_s; `alpha` None is the Coulomb model (alpha = 1)."""

    name: str = "coulomb"
    alpha: FrictionScale | None = None

    @classmethod
    def coulomb(cls) -> "FrictionModel":
        return cls("coulomb", None)

    @classmethod
    def learned(cls, name: str, alpha: FrictionScale) -> "FrictionModel":
        return cls(name, alpha)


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


def _skew(w: np.ndarray) -> np.ndarray:
    """Skew matrices [w]x for vectors w of shape (..., 3): [w]x @ u = w x u."""
    out = np.zeros(w.shape + (3,))
    out[..., 0, 1], out[..., 0, 2] = -w[..., 2], w[..., 1]
    out[..., 1, 0], out[..., 1, 2] = w[..., 2], -w[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -w[..., 1], w[..., 0]
    return out


_BATCHED_MIN_POINTS = 150  # below this the per-point Pinocchio loop is faster (0.3 ms at 63 points)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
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


def _batched_values(robot: TrayRobot, q, qd, qdd, centroids) -> InertialKinematics:
    """inertial_kinematics without derivatives, all N states at once (serial z-axis chains only).

    The forward pass in base_link axes with classical quantities: for each joint, its origin,
    rotation, angular velocity and acceleration, and the velocity and acceleration of its origin;
    then those of every centroid. 2.4x faster than the per-point loop for 2000 points.
    """
    model = robot.model
    n_points = q.shape[0]
    rotation = np.broadcast_to(np.eye(3), (n_points, 3, 3))
    omega, alpha, velocity, acceleration = (np.zeros((n_points, 3)) for _ in range(4))
    for j in range(1, model.njoints):
        placement = model.jointPlacements[j]
        lever = rotation @ placement.translation  # parent joint origin -> this joint's origin
        acceleration = acceleration + _cross(alpha, lever) + _cross(omega, _cross(omega, lever))
        velocity = velocity + _cross(omega, lever)
        fixed = rotation @ placement.rotation
        cos, sin = np.cos(q[:, j - 1, None]), np.sin(q[:, j - 1, None])
        rotation = np.empty((n_points, 3, 3))
        rotation[:, :, 0] = cos * fixed[:, :, 0] + sin * fixed[:, :, 1]
        rotation[:, :, 1] = cos * fixed[:, :, 1] - sin * fixed[:, :, 0]
        rotation[:, :, 2] = axis = fixed[:, :, 2]
        spin = axis * qd[:, j - 1, None]
        alpha = alpha + axis * qdd[:, j - 1, None] + _cross(omega, spin)
        omega = omega + spin
    tray = model.frames[robot.tray_frame].placement
    tray_rotation = rotation @ tray.rotation
    # Last joint's origin -> each centroid, (N, m, 3).
    lever = (rotation @ tray.translation)[:, None, :] + np.einsum("nij,mj->nmi", tray_rotation, centroids)
    omega, alpha = omega[:, None, :], alpha[:, None, :]
    point_velocity = velocity[:, None, :] + _cross(omega, lever)
    point_acceleration = acceleration[:, None, :] + _cross(alpha, lever) + _cross(omega, _cross(omega, lever))
    return InertialKinematics(
        acceleration=point_acceleration - model.gravity.linear,
        velocity=point_velocity,
        normal=tray_rotation[:, :, 2].copy(),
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
    shift[:, :3, 3:] = -_skew(centroids)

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

    skew_w, skew_v = _skew(w_local), _skew(v_local)
    jac_v, jac_w = jac6[..., :3, :], jac6[..., 3:, :]
    jac_w_world = rot @ jac_w[:, :1]  # (N, 1, 3, 6): angular Jacobian in base_link axes
    dacc_local_dq = da_dq6[..., :3, :] + skew_w @ dv_dq6[..., :3, :] - skew_v @ dv_dq6[..., 3:, :]
    dacc_local_dqd = da_dqd6[..., :3, :] + skew_w @ jac_v - skew_v @ jac_w
    kin.da_dq = rot @ dacc_local_dq - _skew(acc_world) @ jac_w_world
    kin.da_dqd = rot @ dacc_local_dqd
    kin.da_dqdd = rot @ jac_v
    kin.dv_dq = rot @ dv_dq6[..., :3, :] - _skew(velocity) @ jac_w_world
    kin.dv_dqd = kin.da_dqdd.copy()
    # dn/dq_k = w_k x n with w_k the k-th angular Jacobian column (same for every point).
    kin.dn_dq = -_skew(kin.normal) @ jac_w_world[:, 0]
    return kin


@dataclasses.dataclass
class FrictionConstraints:
    """Friction and lift-off constraint values (>= 0 is safe) and their Jacobians.

    Shapes: values (N, m); Jacobians (N, m, 6) with respect to q, qd and qdd.
    """

    cone: np.ndarray  # h, the smooth exact cone function, m/s^2
    cone_dq: np.ndarray
    cone_dqd: np.ndarray
    cone_dqdd: np.ndarray
    normal_acceleration: np.ndarray  # s = a . n, m/s^2 (lift-off constraint: s - eps >= 0)
    normal_dq: np.ndarray
    normal_dqd: np.ndarray
    normal_dqdd: np.ndarray
    margin: np.ndarray  # exact margin mu s - ||t||, m/s^2
    mu: np.ndarray  # effective friction coefficient at each point


def contact_terms(
    kin: InertialKinematics, mu_s, model: FrictionModel | None = FrictionModel()
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """s = a . n, ||t||^2, mu and d mu / d speed at every point and object (each (N, m)).

    model None counts as Coulomb (for reporting the margin of unconstrained motions).
    """
    a = kin.acceleration
    mu_s = np.asarray(mu_s, dtype=float)[None, :]
    s = np.einsum("nmk,nk->nm", a, kin.normal)
    tangential = a - s[..., None] * kin.normal[:, None, :]  # formed directly: |a|^2 - s^2 cancels near t = 0
    tangential_sq = np.einsum("nmk,nmk->nm", tangential, tangential)
    if model is None or model.alpha is None:
        return s, tangential_sq, np.broadcast_to(mu_s, s.shape).copy(), np.zeros_like(s)
    alpha, dalpha = model.alpha(np.linalg.norm(kin.velocity, axis=-1))
    return s, tangential_sq, alpha * mu_s, dalpha * mu_s


def friction_constraints(
    kin: InertialKinematics, mu_s: np.ndarray, model: FrictionModel = FrictionModel()
) -> FrictionConstraints:
    """The cone and lift-off constraints for objects with static coefficients mu_s (m,)."""
    a, n = kin.acceleration, kin.normal[:, None, :]
    s, tangential_sq, mu, dmu_dspeed = contact_terms(kin, mu_s, model)
    accel_sq = np.einsum("nmk,nmk->nm", a, a)

    # s and ||a||^2 against the joint coordinates.
    n_b = np.broadcast_to(n, a.shape)
    ds_dq = np.einsum("nmk,nmkj->nmj", n_b, kin.da_dq) + np.einsum("nmk,nkj->nmj", a, kin.dn_dq)
    ds_dqd = np.einsum("nmk,nmkj->nmj", n_b, kin.da_dqd)
    ds_dqdd = np.einsum("nmk,nmkj->nmj", n_b, kin.da_dqdd)
    da2_dq = 2.0 * np.einsum("nmk,nmkj->nmj", a, kin.da_dq)
    da2_dqd = 2.0 * np.einsum("nmk,nmkj->nmj", a, kin.da_dqd)
    da2_dqdd = 2.0 * np.einsum("nmk,nmkj->nmj", a, kin.da_dqdd)

    # Partial derivatives of c with respect to s, |a|^2 and mu, piece by piece.
    cone = cone_function(s, tangential_sq, mu)
    inside = _inside_cone(s, tangential_sq, mu)
    s_safe = np.where(inside, s, 1.0)
    tangential = np.sqrt(tangential_sq)
    t_safe = np.where(inside, 1.0, np.maximum(tangential, 1e-12))
    # inside: c = mu s / 2 - (|a|^2 - s^2) / (2 mu s)
    # outside: c = mu s - sqrt(|a|^2 - s^2)
    dh_ds = np.where(inside, 0.5 * mu + accel_sq / (2.0 * mu * s_safe**2) + 1.0 / (2.0 * mu), mu + s / t_safe)
    dh_da2 = np.where(inside, -1.0 / (2.0 * mu * s_safe), -0.5 / t_safe)
    dh_dmu = np.where(inside, 0.5 * s_safe + tangential_sq / (2.0 * mu**2 * s_safe), s)

    cone_dq = dh_ds[..., None] * ds_dq + dh_da2[..., None] * da2_dq
    cone_dqd = dh_ds[..., None] * ds_dqd + dh_da2[..., None] * da2_dqd
    cone_dqdd = dh_ds[..., None] * ds_dqdd + dh_da2[..., None] * da2_dqdd
    if model.alpha is not None:
        speed = np.linalg.norm(kin.velocity, axis=-1)
        unit_v = kin.velocity / np.maximum(speed, 1e-12)[..., None]
        dspeed_dq = np.einsum("nmk,nmkj->nmj", unit_v, kin.dv_dq)
        dspeed_dqd = np.einsum("nmk,nmkj->nmj", unit_v, kin.dv_dqd)
        cone_dq += (dh_dmu * dmu_dspeed)[..., None] * dspeed_dq
        cone_dqd += (dh_dmu * dmu_dspeed)[..., None] * dspeed_dqd

    return FrictionConstraints(
        cone=cone,
        cone_dq=cone_dq,
        cone_dqd=cone_dqd,
        cone_dqdd=cone_dqdd,
        normal_acceleration=s,
        normal_dq=ds_dq,
        normal_dqd=ds_dqd,
        normal_dqdd=ds_dqdd,
        margin=mu * s - tangential,
        mu=mu,
    )


def _inside_cone(s: np.ndarray, tangential_sq: np.ndarray, mu: np.ndarray) -> np.ndarray:
    return (s > 0.0) & (tangential_sq <= (mu * s) ** 2)


def cone_function(s: np.ndarray, tangential_sq: np.ndarray, mu: np.ndarray) -> np.ndarray:
    """The C^1 cone function c (m/s^2) from s = a . n, ||t||^2 and mu; c >= 0 iff in the cone."""
    inside = _inside_cone(s, tangential_sq, mu)
    s_safe = np.where(inside, s, 1.0)
    inner = (mu**2 * s_safe**2 - tangential_sq) / (2.0 * mu * s_safe)
    return np.where(inside, inner, mu * s - np.sqrt(tangential_sq))


def friction_margin(
    robot: TrayRobot, q, qd, qdd, centroids, mu_s, model: FrictionModel | None = FrictionModel()
) -> tuple[np.ndarray, np.ndarray]:
    """Exact friction margin mu s - ||t|| and normal acceleration s (both (N, m), m/s^2).

    model None reports the Coulomb margin (how far an unconstrained motion slips).

    The values only, for checking sampled trajectories; no derivatives are formed.
    """
    kin = inertial_kinematics(robot, q, qd, qdd, centroids, derivatives=False)
    s, tangential_sq, mu, _ = contact_terms(kin, mu_s, model)
    return mu * s - np.sqrt(tangential_sq), s


def measure_static_friction(slides_at: Callable[[float], bool], step: float = 0.01, max_tilt: float = 1.5) -> float:
    """The paper's one-shot measurement: tilt by `step` rad until the object first slides.

    `slides_at(theta)` tilts the tray statically to theta (rad) and says whether the object
    slides. Returns mu_s = tan(theta_min); raises ValueError if nothing slides by `max_tilt`.
    """
    for k in range(1, int(math.floor(max_tilt / step)) + 1):
        theta = k * step
        if slides_at(theta):
            return math.tan(theta)
    raise ValueError(f"the object did not slide on a tray tilted up to {max_tilt} rad")


def cone_tilt_slides(robot: TrayRobot, q_level: np.ndarray, obj: TransportedObject) -> Callable[[float], bool]:
    """slides_at(theta) for a tray held still, tilted by theta about its x axis from q_level.

    The tilt is made by the IK (tray origin fixed) and judged by the Coulomb cone at the
    object's centroid with the arm at rest: only gravity acts.
    """
    level_pose = robot.tray_pose(q_level)
    zeros = np.zeros((1, 6))

    def slides_at(theta: float) -> bool:
        tilt = np.eye(4)
        tilt[1:3, 1:3] = [[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]]
        q = robot.ik_tray_nearest(level_pose @ tilt, seed=q_level)
        margin, _ = friction_margin(robot, q[None, :], zeros, zeros, [obj.centroid], [obj.mu_s])
        return bool(margin[0, 0] < 0.0)

    return slides_at


MAX_CURVE_POINTS = 4096  # samples of a friction curve: 1 mm/s spacing up to 4 m/s, 200 KiB of interpolant


class SampledFrictionScale:
    """alpha(speed) from a sampled curve (speeds in m/s increasing, alphas), C^1 via PCHIP.

    Held constant beyond the sampled speeds (derivative 0), so the planner never
    extrapolates a trend it was not trained on.

    alpha is a reduction of the measured friction, so every sample must lie in (0, 1]: a
    model may make the planner more careful than Coulomb, never less. PCHIP does not
    overshoot (on each interval it stays between the samples at its ends), so the whole
    curve then lies in (0, 1]. At most MAX_CURVE_POINTS samples. ValueError says what is wrong.
    """

    def __init__(self, speeds, alphas):
        from scipy.interpolate import PchipInterpolator

        speeds, alphas = np.asarray(speeds, dtype=float), np.asarray(alphas, dtype=float)
        if speeds.ndim != 1 or speeds.shape != alphas.shape or len(speeds) < 2:
            raise ValueError("a sampled friction curve needs >= 2 speeds and as many alphas")
        if len(speeds) > MAX_CURVE_POINTS:
            raise ValueError(f"a sampled friction curve has {len(speeds)} points; at most {MAX_CURVE_POINTS} are taken")
        if not (np.all(np.isfinite(speeds)) and np.all(np.isfinite(alphas))):
            raise ValueError("a sampled friction curve must be finite")
        if np.any(np.diff(speeds) <= 0.0) or speeds[0] < 0.0:
            raise ValueError("speeds of a friction curve must be >= 0 and strictly increasing")
        outside = (alphas <= 0.0) | (alphas > 1.0)
        if np.any(outside):
            worst = int(np.argmax(outside))
            raise ValueError(
                f"alphas of a friction curve must be in (0, 1] (a reduction of the measured friction): "
                f"alpha = {alphas[worst]:.6g} at {speeds[worst]:.4g} m/s"
            )
        self.speeds, self.alphas = speeds, alphas
        self._curve = PchipInterpolator(speeds, alphas, extrapolate=False)
        self._slope = self._curve.derivative()

    def __call__(self, speed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        speed = np.asarray(speed, dtype=float)
        clipped = np.clip(speed, self.speeds[0], self.speeds[-1])
        inside = (speed >= self.speeds[0]) & (speed <= self.speeds[-1])
        return self._curve(clipped), np.where(inside, self._slope(clipped), 0.0)
