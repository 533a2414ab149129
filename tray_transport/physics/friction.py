"""The friction constraints on the inertial acceleration at the objects on the tray.

For an object whose centroid c sits fixed on the tray, the tray must supply the specific
force a = (classical acceleration of c) - g (physics.inertial). With n the tray's outward
normal, the object stays put while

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
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from tray_transport.model.robot import TrayRobot
from tray_transport.physics.inertial import InertialKinematics, inertial_kinematics

STANDARD_GRAVITY = 9.81  # m/s^2, as in the Pinocchio model and the paper
LIFT_OFF_EPSILON = 0.5  # m/s^2, default lower bound on a . n (the object stays pressed)
SIM_TRUTH_NAME = "sim_truth"  # the simulated cell's own alpha_true (sim.truth_model): never trained, never the default


class FrictionScale(Protocol):
    """alpha(speed) and d alpha / d speed for speeds in m/s (any array shape)."""

    def __call__(self, speed: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...


@dataclasses.dataclass(frozen=True)
class FrictionModel:
    """mu = alpha(||v||) mu_s; `alpha` None is the Coulomb model (alpha = 1)."""

    name: str = "coulomb"
    alpha: FrictionScale | None = None
    version: int = 0  # a learned model's version, as its trainer numbered it (0: Coulomb)

    @classmethod
    def coulomb(cls) -> FrictionModel:
        return cls("coulomb", None)

    @classmethod
    def learned(cls, name: str, alpha: FrictionScale, version: int = 0) -> FrictionModel:
        return cls(name, alpha, version)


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
    kin: InertialKinematics, mu_s: ArrayLike, model: FrictionModel | None = FrictionModel()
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
    inside = inside_cone(s, tangential_sq, mu)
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


def inside_cone(s: np.ndarray, tangential_sq: np.ndarray, mu: np.ndarray) -> np.ndarray:
    """Where the inner piece of the cone function holds: s > 0 and ||t|| <= mu s."""
    return (s > 0.0) & (tangential_sq <= (mu * s) ** 2)


def cone_function(s: np.ndarray, tangential_sq: np.ndarray, mu: np.ndarray) -> np.ndarray:
    """The C^1 cone function c (m/s^2) from s = a . n, ||t||^2 and mu; c >= 0 iff in the cone."""
    inside = inside_cone(s, tangential_sq, mu)
    s_safe = np.where(inside, s, 1.0)
    inner = (mu**2 * s_safe**2 - tangential_sq) / (2.0 * mu * s_safe)
    return np.where(inside, inner, mu * s - np.sqrt(tangential_sq))


def friction_margin(
    robot: TrayRobot,
    q: ArrayLike,
    qd: ArrayLike,
    qdd: ArrayLike,
    centroids: ArrayLike,
    mu_s: ArrayLike,
    model: FrictionModel | None = FrictionModel(),
) -> tuple[np.ndarray, np.ndarray]:
    """Exact friction margin mu s - ||t|| and normal acceleration s (both (N, m), m/s^2).

    model None reports the Coulomb margin (how far an unconstrained motion slips).

    The values only, for checking sampled trajectories; no derivatives are formed.
    """
    kin = inertial_kinematics(robot, q, qd, qdd, centroids, derivatives=False)
    s, tangential_sq, mu, _ = contact_terms(kin, mu_s, model)
    return mu * s - np.sqrt(tangential_sq), s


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

    def __init__(self, speeds: ArrayLike, alphas: ArrayLike):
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
