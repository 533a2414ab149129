"""The simulated workcell's own friction scale, alpha_true(v), as a friction model: the oracle.

The mock knows how its tray vibrates (sim.tray_physics.VibrationModel), and so the effective
friction scale of its contact,

    alpha_true(v) = 1 - peak * (A_z(v) / g + A_t(v) / (mu_s g)),   A(v) = gain * g * v^p,

with v the tray speed (m/s), peak the largest value of the vibration waveform, mu_s the static
coefficient and g = STANDARD_GRAVITY. An object stays stuck while ||t|| <= mu_s (s + A_z w(t))
with s = a.n; the worst case over the waveform w gives alpha = 1 - peak A_z / s, and the law takes
s = g (a level tray that neither rises nor sinks). Planning with it and the true mu_s gives the
fastest transports of the simulated cell that do not slide: the yardstick of every learned model.

alpha_true reaches 0 at a finite speed, and a planner's alpha must stay in (0, 1]: the law is
floored at `floor`, blended into it by a cubic (C^1) over `blend` m/s on either side of the speed
where the law meets the floor; beyond it the cone is nearly closed and no transport accelerates.
It is published as a sampled curve (`sim_truth_curve`), which the planner interpolates with PCHIP
(physics.friction.SampledFrictionScale) after the same checks as any model. Simulation only: a
real cell has no alpha_true to publish, and the trainer refuses to train under SIM_TRUTH_NAME.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from tray_transport.physics.friction import MAX_CURVE_POINTS, SIM_TRUTH_NAME, FrictionModel
from tray_transport.sim.tray_physics import VibrationModel

__all__ = ["SIM_TRUTH_NAME", "SIM_TRUTH_MU_S", "TrueFrictionScale", "sim_truth_curve", "sim_truth_model"]

SIM_TRUTH_MU_S = 0.17  # mu_s the published curve is taken at: the most slippery demo material (glass);
# only tangential vibration makes alpha_true depend on it, and a lower mu_s gives a lower alpha
CURVE_STEP = 0.002  # m/s between the published curve's samples


@dataclasses.dataclass(frozen=True)
class TrueFrictionScale:
    """alpha_true(v) of a VibrationModel for objects of static coefficient mu_s (FrictionScale protocol).

    speed in m/s (any shape); returns (alpha, d alpha / d speed), alpha in [floor, 1], C^1.
    """

    vibration: VibrationModel
    mu_s: float = SIM_TRUTH_MU_S
    floor: float = 0.02
    blend: float = 0.05  # m/s

    def __post_init__(self) -> None:
        if not 0.0 < self.floor < 1.0:
            raise ValueError(f"floor must be in (0, 1), got {self.floor}")
        if self.blend <= 0.0:
            raise ValueError(f"blend must be > 0 m/s, got {self.blend}")
        if not self.mu_s > 0.0:
            raise ValueError(f"mu_s must be > 0, got {self.mu_s}")

    @property
    def gain(self) -> float:
        """1 - alpha_true at 1 m/s: peak * (normal_gain + tangential_gain / mu_s)."""
        v = self.vibration
        return float(v.peak * (v.normal_gain + v.tangential_gain / self.mu_s))

    def raw(self, speed) -> tuple[np.ndarray, np.ndarray]:
        """The unfloored law 1 - gain v^p and its slope (may go below 0)."""
        speed = np.abs(np.asarray(speed, dtype=float))
        p = self.vibration.exponent
        with np.errstate(divide="ignore", invalid="ignore"):
            slope = np.where(speed > 0.0, -self.gain * p * speed ** (p - 1.0), -self.gain if p == 1.0 else 0.0)
        return 1.0 - self.gain * speed**p, slope

    def floor_speed(self) -> float:
        """Speed (m/s) where the raw law meets the floor; inf for a law that never falls."""
        if self.gain <= 0.0 or self.vibration.exponent <= 0.0:
            return np.inf
        return float(((1.0 - self.floor) / self.gain) ** (1.0 / self.vibration.exponent))

    def __call__(self, speed) -> tuple[np.ndarray, np.ndarray]:
        speed = np.abs(np.asarray(speed, dtype=float))
        alpha, slope = self.raw(speed)
        v_floor = self.floor_speed()
        if not np.isfinite(v_floor):
            return alpha, slope
        # Cubic Hermite from (v_b, law, law') to (v_e, floor, 0).
        v_b, v_e = max(v_floor - self.blend, 0.0), v_floor + self.blend
        a_b, s_b = (float(x) for x in self.raw(v_b))
        width = v_e - v_b
        x = np.clip((speed - v_b) / width, 0.0, 1.0)
        h00, h10, h01 = 2 * x**3 - 3 * x**2 + 1, x**3 - 2 * x**2 + x, -2 * x**3 + 3 * x**2
        d00, d10, d01 = (6 * x**2 - 6 * x) / width, (3 * x**2 - 4 * x + 1) / width, (-6 * x**2 + 6 * x) / width
        cubic = h00 * a_b + h10 * width * s_b + h01 * self.floor
        cubic_slope = d00 * a_b + d10 * width * s_b + d01 * self.floor
        inside = speed < v_b
        alpha = np.where(inside, alpha, np.maximum(cubic, self.floor))
        slope = np.where(inside, slope, np.where(cubic > self.floor, cubic_slope, 0.0))
        return alpha, slope


def sim_truth_model(vibration: VibrationModel, mu_s: float = SIM_TRUTH_MU_S) -> FrictionModel:
    """The mock's own law as a FrictionModel named SIM_TRUTH_NAME (evaluated exactly, not sampled)."""
    return FrictionModel.learned(SIM_TRUTH_NAME, TrueFrictionScale(vibration, mu_s))


def sim_truth_curve(vibration: VibrationModel, mu_s: float = SIM_TRUTH_MU_S) -> tuple[np.ndarray, np.ndarray]:
    """alpha_true sampled CURVE_STEP m/s apart from 0 to just past where it reaches its floor (at most
    MAX_CURVE_POINTS samples, up to 4 m/s for a law that falls slower): the FrictionModel message's curve."""
    scale = TrueFrictionScale(vibration, mu_s)
    top = min(scale.floor_speed() + 2.0 * scale.blend, 4.0)
    points = min(int(np.ceil(top / CURVE_STEP)) + 1, MAX_CURVE_POINTS)
    speeds = np.linspace(0.0, top, points)
    return speeds, scale(speeds)[0]
