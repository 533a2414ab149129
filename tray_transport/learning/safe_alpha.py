"""alpha(v) the planner may trust: monotone, below the evidence, conservative beyond the data.

Evidence comes in two kinds, both (speed m/s, alpha):

- onsets: a slip was heard there, so alpha_true(v) <= alpha (the object had reached a threshold
  that is at least the worst case; timing errors of the detector scatter it both ways);
- held: nothing slid while alpha was asked for a whole vibration period, so alpha_true(u) >= alpha
  for every u <= v (alpha does not increase with speed).

The fit, on knots every `knot_spacing` m/s from 0 to the fastest evidence:

1. central: the non-increasing piecewise-linear curve nearest the onsets in a Huber sense
   (iteratively reweighted bounded least squares, scipy.optimize.lsq_linear, with a small penalty on
   second differences); knots slower than the slowest onset take its value (flat, not the paper's
   alpha = 1 at v = 0: a tilt-measured mu_s is high by up to one tilt step, and alpha = 1 at low
   speed then slides every object at the start of a transport);
2. conservative: the central curve lowered by z * sigma(v) + `margin`, sigma(v) the robust spread
   of the onsets below it near v (1.4826 * kernel-weighted median deviation of the lower half:
   false alarms do not widen it, nor do onsets heard above alpha) and z the normal quantile that
   leaves `below_fraction` of Gaussian scatter below the curve (0: `margin` only), then made
   non-increasing by its running minimum;
   and capped `margin` below the central curve plus the local `cap_quantile` of the onsets' residuals
   near each knot (a dense cluster of low slips, from a cell that has changed say, is not averaged
   away as outliers);
3. held: where the held bounds prove more friction than that, the curve is raised to them, never
   above the central curve (a held bound is the grip the tray actually kept);
4. beyond the fastest onset v_on only held bounds prove anything. `extrapolation` "speed_limit"
   follows them there (never above alpha(v_on)) up to the fastest held bound v_top, then lets the
   curve fall to `floor` over `speed_margin` m/s (a cubic; the planner cannot accelerate where alpha
   is at the floor, so its transports stay below ~v_top + speed_margin, and each round that holds
   its grip there moves v_top on); "power" continues it as alpha(v_on) - d ((v / v_on)^p - 1), with
   d = 1 - central(v_on) and p an upper bound of the exponent of 1 - central = c v^p over the upper
   half of the data (at least 1, at most `max_exponent`): a lower confidence bound that falls at
   least as steeply as the data, raised to the held bounds where they prove more.

The result is published as a sampled curve (0.01 m/s apart, from 0 to where it meets the floor)
which the planner interpolates with PCHIP (friction.SampledFrictionScale): non-increasing samples
give a non-increasing C^1 alpha(v) in [floor, 1], held at the floor beyond.

`check_conservative` is the trainer's refusal: a model is not published if more than
`max_below_fraction` of the validation onsets lie below it by more than `tolerance` (it claims more
friction than where slips were heard), or if it rises with speed, or leaves (0, 1].
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
from scipy.stats import norm

from tray_transport.learning.alpha_model import TrainedAlpha
from tray_transport.learning.robust_fit import (
    CURVE_STEP,
    local_quantile,
    local_spread,
    monotone_fit,
    supported_top,
)
from tray_transport.physics.friction import FrictionScale, SampledFrictionScale

SPEED_LIMIT = "speed_limit"
POWER = "power"
EXTRAPOLATIONS = (SPEED_LIMIT, POWER)


class UnsafeModel(ValueError):
    """A fitted alpha the planner must not get; the message says why."""


class TooFewOnsets(ValueError):
    """Not enough heard slips to fit alpha(v); the message says how many."""


@dataclasses.dataclass(frozen=True)
class SafeAlphaSettings:
    """How the safe alpha(v) is fitted (alpha dimensionless, speeds m/s)."""

    knot_spacing: float = 0.1  # m/s between the knots of the piecewise-linear fit
    smoothing: float = 0.3  # weight of the knots' second differences against the data (per sample)
    huber: float = 0.02  # alpha: residuals beyond this count linearly (outliers weigh less)
    below_fraction: float = 0.1  # of Gaussian scatter about the central fit left below the curve (0: margin only)
    margin: float = 0.02  # alpha taken off below that quantile
    spread_bandwidth: float = 0.15  # m/s: the onsets' scatter (and the cap's quantile) is taken this near each knot
    cap_quantile: float = 0.2  # the curve stays `margin` below this local quantile of the onsets (0: no cap)
    measurement_floor: float = 0.01  # alpha: an onset's sd is hypot(this, its uncertainty); weights 1 / sd^2
    min_support: float = 3.0  # onsets' worth of weight within spread_bandwidth below the top of the trained range
    use_held: bool = True  # raise the curve to the held lower bounds (never above the central fit)
    extrapolation: str = SPEED_LIMIT
    speed_margin: float = 0.1  # m/s beyond the fastest evidence over which "speed_limit" falls to the floor
    max_exponent: float = 3.0  # the steepest "power" extrapolation
    floor: float = 0.05  # alpha never below this (the planner needs alpha > 0)
    min_onsets: int = 5

    def __post_init__(self) -> None:
        if self.extrapolation not in EXTRAPOLATIONS:
            raise ValueError(f"extrapolation must be one of {EXTRAPOLATIONS}, got {self.extrapolation!r}")
        for name in ("knot_spacing", "speed_margin", "huber"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if not 0.0 <= self.below_fraction < 0.5:
            raise ValueError(f"below_fraction must be in [0, 0.5), got {self.below_fraction}")
        if not 0.0 < self.floor < 1.0:
            raise ValueError(f"floor must be in (0, 1), got {self.floor}")
        if self.margin < 0.0 or self.smoothing < 0.0:
            raise ValueError("margin and smoothing must be >= 0")
        if self.max_exponent < 1.0:
            raise ValueError(f"max_exponent must be >= 1, got {self.max_exponent}")


@dataclasses.dataclass
class SafeAlpha:
    """A fitted safe alpha(v): the published curve and what it was made of."""

    speeds: np.ndarray  # m/s, the curve's samples (CURVE_STEP apart), from 0
    alphas: np.ndarray  # non-increasing, in [floor, 1]
    knots: np.ndarray  # m/s
    central: np.ndarray  # the central fit at the knots
    conservative: np.ndarray  # the curve at the knots (after the shift, the held bounds)
    shift: np.ndarray  # alpha the central fit was lowered by at the knots (z sigma(v) + margin)
    speed_range: tuple[float, float]  # m/s of the evidence (onsets and held bounds)
    num_onsets: int
    num_held: int
    settings: SafeAlphaSettings

    def scale(self) -> SampledFrictionScale:
        """The planner's FrictionScale (PCHIP through the samples, held at the last beyond)."""
        return SampledFrictionScale(self.speeds, self.alphas)

    def __call__(self, speed) -> tuple[np.ndarray, np.ndarray]:
        return self.scale()(speed)

    def central_at(self, speed) -> np.ndarray:
        """The central fit at speeds (m/s), flat beyond its knots."""
        return np.interp(np.asarray(speed, dtype=float), self.knots, self.central)


def _held_bound(held_speeds: np.ndarray, held_alphas: np.ndarray, speeds: np.ndarray) -> np.ndarray:
    """LB(v) = max{alpha_j : v_j >= v} at speeds (-inf where no bound reaches)."""
    if not len(held_speeds):
        return np.full(len(speeds), -np.inf)
    order = np.argsort(held_speeds)
    v, a = held_speeds[order], held_alphas[order]
    suffix_max = np.maximum.accumulate(a[::-1])[::-1]  # max over j >= i
    index = np.searchsorted(v, speeds, side="left")
    out = np.full(len(speeds), -np.inf)
    inside = index < len(v)
    out[inside] = suffix_max[index[inside]]
    return out


def _power_exponent(knots: np.ndarray, values: np.ndarray, v_low: float, v_top: float, max_exponent: float) -> float:
    """An upper bound (estimate + 2 standard errors, in [1, max_exponent]) of p in 1 - alpha = c v^p
    over the upper half of the data's speeds, where 1 - alpha >= 0.02."""
    keep = (knots >= max(v_low, 0.5 * v_top)) & (knots > 0.0) & (1.0 - values >= 0.02)
    if keep.sum() < 3:
        return max_exponent
    x, y = np.log(knots[keep]), np.log(1.0 - values[keep])
    design = np.column_stack([np.ones_like(x), x])
    coefficients, residuals, *_ = np.linalg.lstsq(design, y, rcond=None)
    dof = max(len(x) - 2, 1)
    sigma2 = float(residuals[0]) / dof if len(residuals) else 0.0
    covariance = sigma2 * np.linalg.inv(design.T @ design)
    p = coefficients[1] + 2.0 * math.sqrt(max(covariance[1, 1], 0.0))
    return float(np.clip(p, 1.0, max_exponent))


def _falloff(v_start: float, a_start: float, slope: float, width: float, floor: float) -> tuple[np.ndarray, np.ndarray]:
    """Samples (CURVE_STEP apart, after v_start) of a monotone cubic from (a_start, slope) to (floor, 0)
    over `width` m/s, then one sample at the floor."""
    beyond = np.arange(v_start + CURVE_STEP, v_start + width + 1e-9, CURVE_STEP)
    x = (beyond - v_start) / width
    slope = max(min(slope, 0.0), -3.0 * (a_start - floor) / width)  # no overshoot below the floor
    h00, h10, h01 = 2 * x**3 - 3 * x**2 + 1, x**3 - 2 * x**2 + x, -2 * x**3 + 3 * x**2
    tail = h00 * a_start + h10 * width * slope + h01 * floor
    last = beyond[-1] if len(beyond) else v_start
    return np.append(beyond, last + CURVE_STEP), np.append(tail, floor)


def _curve(
    knots: np.ndarray,
    conservative: np.ndarray,
    central: np.ndarray,
    held_v: np.ndarray,
    held_a: np.ndarray,
    settings: SafeAlphaSettings,
    v_low: float,
) -> tuple[np.ndarray, np.ndarray, float]:
    """The published samples (CURVE_STEP apart from 0), and the top speed of the evidence used (m/s).

    Up to the fastest onset (the last knot): the conservative knots. Beyond it only the held bounds
    prove anything: "speed_limit" follows them (never above the value at the fastest onset) up to
    the fastest held bound, then falls to the floor over speed_margin; "power" continues the
    central fall from the fastest onset, raised to the held bounds where they prove more.
    """
    floor = settings.floor
    v_on, a_on = float(knots[-1]), float(conservative[-1])
    inside = np.arange(0.0, v_on + 1e-12, CURVE_STEP)
    curve = np.interp(inside, knots, conservative)
    held_top = float(held_v.max()) if len(held_v) else v_on
    slope = (conservative[-1] - conservative[-2]) / (knots[-1] - knots[-2]) if len(knots) >= 2 else 0.0
    if settings.extrapolation == SPEED_LIMIT:
        top = v_on
        if held_top > v_on + CURVE_STEP:
            proven_speeds = np.arange(v_on + CURVE_STEP, held_top + 1e-9, CURVE_STEP)
            proven = np.minimum(_held_bound(held_v, held_a, proven_speeds + CURVE_STEP), a_on)
            keep = proven > floor
            if keep.any():
                last = int(np.flatnonzero(keep)[-1])
                proven_speeds, proven = proven_speeds[: last + 1], np.maximum(proven[: last + 1], floor)
                inside, curve = np.append(inside, proven_speeds), np.append(curve, proven)
                top, slope = float(proven_speeds[-1]), 0.0
        tail_speeds, tail = _falloff(float(inside[-1]), float(curve[-1]), slope, settings.speed_margin, floor)
    else:
        top = max(v_on, held_top)
        p = _power_exponent(knots, central, v_low, v_on, settings.max_exponent)
        deficit = max(1.0 - float(central[-1]), 0.01)  # a flat law still falls beyond its data
        v_end = max(v_on * ((a_on - floor) / deficit + 1.0) ** (1.0 / p), held_top)
        tail_speeds = np.arange(v_on + CURVE_STEP, v_end + 2 * CURVE_STEP + 1e-9, CURVE_STEP)
        tail = a_on - deficit * ((tail_speeds / v_on) ** p - 1.0)
        if len(held_v):
            tail = np.maximum(tail, np.minimum(_held_bound(held_v, held_a, tail_speeds + CURVE_STEP), a_on))
        tail[-1] = floor
    speeds = np.concatenate([inside, tail_speeds])
    alphas = np.minimum.accumulate(np.clip(np.concatenate([curve, tail]), floor, 1.0))
    return speeds, alphas, top


def fit_safe_alpha(
    onsets: Sequence[Sequence[float]],
    held: Sequence[tuple[float, float]] = (),
    settings: SafeAlphaSettings = SafeAlphaSettings(),
    central_model: FrictionScale | None = None,
) -> SafeAlpha:
    """The safe alpha(v) from onsets, (speed m/s, alpha) or (speed, alpha, uncertainty) triples, and held
    bounds, (speed, alpha) pairs; TooFewOnsets if fewer than settings.min_onsets onsets.

    An onset's uncertainty (alpha, slip_evidence.AlphaEvidence.uncertainty) weighs it by
    1 / (measurement_floor^2 + uncertainty^2) in the fit, the spread and the cap.

    central_model: a FrictionScale to use as the central fit instead of step 1 (the paper's MLP,
    learning.ExportedAlpha, say); it is made non-increasing by its running minimum over the knots.
    """
    onsets = np.asarray(onsets, dtype=float)
    onsets = onsets.reshape(-1, onsets.shape[-1] if onsets.ndim == 2 else 2)
    if onsets.shape[1] == 2:
        onsets = np.column_stack([onsets, np.zeros(len(onsets))])
    held = np.asarray(held, dtype=float).reshape(-1, 2)
    for name, values in (("onset", onsets), ("held", held)):
        if not np.all(np.isfinite(values)) or np.any(values[:, 0] < 0.0):
            raise ValueError(f"{name} evidence must be finite with speeds >= 0")
    if len(onsets) < settings.min_onsets:
        raise TooFewOnsets(f"{len(onsets)} heard slips; at least {settings.min_onsets} are needed")
    speeds, alphas = onsets[:, 0], np.clip(onsets[:, 1], -1.0, 2.0)
    weights = settings.measurement_floor**2 / (settings.measurement_floor**2 + onsets[:, 2] ** 2)  # in (0, 1]
    held_v, held_a = (held[:, 0], held[:, 1]) if settings.use_held else (np.zeros(0), np.zeros(0))
    # The knots span the speeds the onsets support (min_support samples' worth of weight within the
    # bandwidth); beyond, the few fastest slips only pull the last knot down, and held bounds alone
    # prove more.
    top = supported_top(speeds, weights, settings.spread_bandwidth, settings.min_support)
    step = settings.knot_spacing
    knots = np.arange(0.0, top - 0.25 * step, step)
    knots = np.append(knots, top) if len(knots) else np.array([0.0, max(top, step)])
    if central_model is None:
        central = monotone_fit(speeds, alphas, knots, settings.smoothing, settings.huber, weights=weights)
    else:
        central = np.minimum.accumulate(np.clip(np.asarray(central_model(knots)[0], dtype=float), -1.0, 1.0))
    v_low = float(speeds[weights >= 0.1].min()) if np.any(weights >= 0.1) else float(speeds.min())
    slowest = np.interp(v_low, knots, central)
    central = np.where(knots < v_low, slowest, central)  # flat below the slowest slip
    residuals = alphas - np.interp(speeds, knots, central)
    spread = local_spread(speeds, residuals, knots, settings.spread_bandwidth, sample_weights=weights)
    z = float(norm.ppf(1.0 - settings.below_fraction)) if settings.below_fraction > 0 else 0.0
    shift = z * spread + settings.margin
    conservative = central - shift
    if settings.cap_quantile > 0.0:
        # No more friction than most slips heard nearby allow, whatever the fit: a dense cluster of low
        # slips (the cell has changed, or one speed band is worse) is not averaged away as outliers.
        below = local_quantile(
            speeds, residuals, knots, settings.spread_bandwidth, settings.cap_quantile, sample_weights=weights
        )
        conservative = np.minimum(conservative, central + below - settings.margin)
    conservative = np.minimum.accumulate(conservative)
    if len(held_v):
        # A bound proven at v_j holds on [0, v_j]; between knots the curve is linear, so the bound
        # used at a knot is the one holding up to the next knot.
        next_knot = np.append(knots[1:], knots[-1] + step)
        proven = _held_bound(held_v, held_a, next_knot)
        conservative = np.maximum(conservative, np.minimum(proven, central))
    conservative = np.minimum.accumulate(np.clip(conservative, settings.floor, 1.0))
    curve_speeds, curve_alphas, top = _curve(knots, conservative, central, held_v, held_a, settings, v_low)
    return SafeAlpha(
        curve_speeds,
        curve_alphas,
        knots,
        central,
        conservative,
        shift,
        (float(min(v_low, held_v.min() if len(held_v) else v_low)), top),
        len(onsets),
        len(held_v),
        settings,
    )


def below_fraction(model: FrictionScale, onsets: Sequence[Sequence[float]], tolerance: float = 0.0) -> float:
    """Fraction of onsets, (speed, alpha) or (speed, alpha, uncertainty), that lie below model(speed) by more
    than `tolerance` + 2 uncertainties (an onset heard while alpha swept fast contradicts little)."""
    onsets = np.asarray(onsets, dtype=float)
    if not onsets.size:
        return 0.0
    onsets = onsets.reshape(-1, onsets.shape[-1])
    uncertainty = onsets[:, 2] if onsets.shape[1] > 2 else np.zeros(len(onsets))
    values = model(onsets[:, 0])[0]
    return float(np.mean(onsets[:, 1] < values - tolerance - 2.0 * uncertainty))


def check_conservative(
    model: FrictionScale,
    onsets: Sequence[Sequence[float]],
    max_below_fraction: float = 0.2,
    tolerance: float = 0.02,
    speeds: np.ndarray | None = None,
) -> None:
    """UnsafeModel unless `model` (a FrictionScale) is in (0, 1], non-increasing on `speeds`, and at
    most `max_below_fraction` of the validation `onsets` lie below it by more than `tolerance` (plus two of
    their uncertainties, see below_fraction)."""
    grid = np.linspace(0.0, 4.0, 401) if speeds is None else np.asarray(speeds, dtype=float)
    values, slopes = (np.asarray(x, dtype=float) for x in model(grid))
    if not (np.all(np.isfinite(values)) and np.all(values > 0.0) and np.all(values <= 1.0)):
        raise UnsafeModel(f"alpha leaves (0, 1]: {values.min():.4g} to {values.max():.4g}")
    if np.any(np.diff(values) > 1e-9) or np.any(slopes > 1e-9):
        worst = int(np.argmax(np.diff(values)))
        raise UnsafeModel(f"alpha rises with speed near {grid[worst]:.3f} m/s (vibration only grows with speed)")
    fraction = below_fraction(model, onsets, tolerance)
    if fraction > max_below_fraction:
        raise UnsafeModel(
            f"{100 * fraction:.0f} % of the {len(onsets)} validation slips lie more than {tolerance} below the model "
            f"(at most {100 * max_below_fraction:.0f} % may): it claims more friction than where slips were heard"
        )


def with_safe_alpha(
    trained: TrainedAlpha,
    speeds: Sequence[float],
    alphas: Sequence[float],
    settings: SafeAlphaSettings = SafeAlphaSettings(),
    max_below_fraction: float = 0.2,
    tolerance: float = 0.02,
) -> tuple[TrainedAlpha, SafeAlpha]:
    """`trained` with the safe alpha(v) of its own slip samples (m/s, alpha) as the curve the planner gets
    (TrainedAlpha.exported), and that fit. TooFewOnsets, or UnsafeModel if the fit fails
    check_conservative on the samples it was fitted to (it claims more friction than they allow)."""
    onsets = np.column_stack([np.asarray(speeds, dtype=float), np.asarray(alphas, dtype=float)])
    safe = fit_safe_alpha(onsets, settings=settings)
    check_conservative(safe, onsets, max_below_fraction, tolerance)
    curve = ([float(x) for x in safe.speeds], [float(x) for x in safe.alphas])
    return dataclasses.replace(trained, safe_curve=curve), safe
