"""The tray's sound without objects as a function of the robot's motion state.

Two stages, both linear in a fixed set of functions phi(x) of the executed motion's state x at
the bin (`StateBasis`, `motion_state.MotionStates`):

1. The spectrum: the power of every 100 Hz bin f of the sliding band, in dB,
   S_f(i) = 10 log10 P_f(i) ~ phi(x_i) . beta_f (one ridge regression with F targets).
2. The band level: the frame whitened by that prediction, w_f = P_f / 10^(S^_f / 10), averaged
   over each band's bins after dropping its `trim` largest (a motor or gear whine is a tone in
   one bin, which a slide, broadband friction noise, is not; a tone that the spectrum model
   misplaces does not move the band), in dB: L_b(i). Its mean c_b(x) ~ phi(x) . gamma_b and its
   spread sigma_b(x) (log sigma^2 linear in the speed, acceleration and jerk terms) are fitted on
   the out-of-fold values of L_b, i.e. with stage 1 fitted without the motion: they describe how
   well the model predicts a motion it has not heard, which is how it is used.

A slide raises L_b above c_b by the slip-to-background ratio of band b (in dB,
10 log10(1 + SBR_b)); a constant gain change of the microphone moves every L_b by the gain in dB
(the detector tracks it, `slip_detector`).

The functions phi, chosen from what makes a tray sound:
- the tray's speed, as ramps in log(v + v0): a piecewise-linear function of log speed, so any
  power law |v|^p (structure-borne noise) and its changes of slope are linear in beta,
  extrapolated as a power law beyond the last knot;
- the tray's acceleration and jerk, likewise in log(|a| + a0) and log(|j| + j0);
- every joint's speed and the fastest joint's speed as hat functions: a motor or gear whine is a
  tone whose frequency follows its joint's speed, so a frequency bin hears it over a range of
  speeds, a bump no power law fits;
- products of hat functions of two of log speed, log acceleration and log jerk (a coarse
  tensor-product surface for each pair): sources driven by different quantities add in power,
  and the logarithm of a sum is not a sum of functions of one variable each. Without them the
  out-of-fold error of planner motions (whose jerk and speed peak at different times) was 0.63 dB
  per motion and 1.18 dB within it on the simulated microphone; with them 0.15 and 0.75 dB.
Ridge weights are chosen by cross-validation grouped by motion (the weight that predicts motions
the fit has not seen). The model is of the motion, not of a trajectory: any motion whose states
lie in the calibrated range can be scored.

`RehearsedBackground` keeps the per-trajectory option: the same predictions from rehearsed
object-free executions of one trajectory, bin by bin.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
import scipy.linalg

from tray_transport.hearing.band_features import BandLayout
from tray_transport.hearing.motion_state import MotionStates

LOG_CHI2_BIAS = -1.2704  # E[log z^2] for z ~ N(0, 1): log sigma^2 = E[log e^2] + 1.2704
POWER_FLOOR = 1e-16  # full scale^2 (-160 dB): below any int16 recording's
MAX_SPECTRUM_DB = 10.0  # dB full scale^2: above any bin's power of a full-scale recording
MAX_SPREAD_DB = 30.0  # dB: a band level's spread is never predicted above this
RIDGE_WEIGHTS = (1e-2, 1e-1, 1.0, 10.0)  # per sample, on standardised functions


def spectrum_db(power: np.ndarray) -> np.ndarray:
    """10 log10 of powers (full scale^2), floored at POWER_FLOOR."""
    return 10.0 * np.log10(np.asarray(power) + POWER_FLOOR)


def band_levels(power: np.ndarray, predicted_spectrum_db: np.ndarray, layout: BandLayout, trim: int) -> np.ndarray:
    """(n, layout.levels) dB: each band's mean whitened power w_f = P_f / 10^(S^_f/10) without its `trim`
    largest bins (the reference band, last, without its layout.reference_trim largest)."""
    ratio = np.asarray(power) / 10.0 ** (np.asarray(predicted_spectrum_db) / 10.0)
    f = layout.frequency_bins
    grouped = np.sort(ratio[:, :f].reshape(len(ratio), layout.bands, layout.bins_per_band), axis=2)
    levels = grouped[:, :, : layout.bins_per_band - trim].mean(axis=2)
    if layout.reference_bins:
        reference = np.sort(ratio[:, f:], axis=1)[:, : layout.reference_bins - layout.reference_trim].mean(axis=1)
        levels = np.column_stack([levels, reference])
    return 10.0 * np.log10(levels + 1e-30)


@dataclasses.dataclass(frozen=True)
class StateBasis:
    """The functions of the motion state the background is linear in (see the module docstring)."""

    speed_offset: float = 0.01  # m/s, v0 in log(v + v0)
    speed_knots: tuple[float, ...] = (0.02, 0.05, 0.1, 0.2, 0.35, 0.5, 0.75, 1.0, 1.4)  # m/s
    acceleration_offset: float = 0.1  # m/s^2
    acceleration_knots: tuple[float, ...] = (0.3, 1.0, 2.0, 4.0)  # m/s^2
    jerk_offset: float = 1.0  # m/s^3
    jerk_knots: tuple[float, ...] = (3.0, 10.0, 30.0)  # m/s^3
    joint_speed_knots: tuple[float, ...] = (0.0, 0.2, 0.4, 0.6, 0.8, 1.0, 1.25, 1.5, 1.75, 2.0, 2.5, 3.2)  # rad/s
    # Knots of the pairwise surfaces (in the same log coordinates as above).
    pair_speed_knots: tuple[float, ...] = (0.0, 0.05, 0.2, 0.5, 1.0, 2.0)  # m/s
    pair_acceleration_knots: tuple[float, ...] = (0.0, 0.5, 2.0, 5.0, 15.0)  # m/s^2
    pair_jerk_knots: tuple[float, ...] = (0.0, 5.0, 20.0, 80.0, 300.0)  # m/s^3

    @property
    def spread_size(self) -> int:
        """The constant and the speed, acceleration and jerk terms: the first columns."""
        return 1 + (1 + len(self.speed_knots)) + (1 + len(self.acceleration_knots)) + (1 + len(self.jerk_knots))

    @property
    def size(self) -> int:
        v, a, j = len(self.pair_speed_knots), len(self.pair_acceleration_knots), len(self.pair_jerk_knots)
        return self.spread_size + 7 * (len(self.joint_speed_knots) - 1) + v * a + v * j + a * j

    def __call__(self, states: MotionStates) -> np.ndarray:
        """(T, size) values of the functions at every bin."""
        columns = [np.ones(len(states))]
        for value, offset, knots in (
            (states.tray_speed, self.speed_offset, self.speed_knots),
            (states.tray_acceleration, self.acceleration_offset, self.acceleration_knots),
            (states.tray_jerk, self.jerk_offset, self.jerk_knots),
        ):
            u = np.log(np.abs(value) + offset)
            columns.append(u)
            columns += [np.maximum(0.0, u - np.log(k + offset)) for k in knots]
        speeds = np.column_stack([states.joint_speeds, states.joint_speeds.max(axis=1)])
        knots = np.asarray(self.joint_speed_knots)
        for j in range(speeds.shape[1]):
            columns += list(_hats(speeds[:, j], knots)[:, 1:].T)  # the first hat is in the constant
        hats = [
            _hats(np.log(np.abs(value) + offset), np.log(np.asarray(knots) + offset))
            for value, offset, knots in (
                (states.tray_speed, self.speed_offset, self.pair_speed_knots),
                (states.tray_acceleration, self.acceleration_offset, self.pair_acceleration_knots),
                (states.tray_jerk, self.jerk_offset, self.pair_jerk_knots),
            )
        ]
        pairs = [
            (a[:, :, None] * b[:, None, :]).reshape(len(states), -1)
            for a, b in ((hats[0], hats[1]), (hats[0], hats[2]), (hats[1], hats[2]))
        ]
        return np.hstack([np.column_stack(columns)] + pairs)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, raw: dict) -> StateBasis:
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in raw.items()})


def _hats(x: np.ndarray, knots: np.ndarray) -> np.ndarray:
    """(len(x), len(knots)) piecewise-linear hat functions at the knots (x clipped to their range)."""
    x = np.clip(x, knots[0], knots[-1])
    out = np.zeros((len(x), len(knots)))
    k = np.clip(np.searchsorted(knots, x, side="right") - 1, 0, len(knots) - 2)
    weight = (x - knots[k]) / (knots[k + 1] - knots[k])
    rows = np.arange(len(x))
    out[rows, k] = 1.0 - weight
    out[rows, k + 1] = weight
    return out


@dataclasses.dataclass
class RidgeFit:
    """y ~ ((x - centre) / scale) . coefficients; the constant column (0) is neither centred nor penalised."""

    coefficients: np.ndarray  # (K, targets)
    centre: np.ndarray  # (K,)
    scale: np.ndarray  # (K,)

    def predict(self, basis: np.ndarray) -> np.ndarray:
        k = len(self.centre)
        return ((basis[:, :k] - self.centre) / self.scale) @ self.coefficients


class _Normal:
    """Per-execution normal-equation blocks of standardised functions, summed over any set of executions."""

    def __init__(self, bases: Sequence[np.ndarray], masks: Sequence[np.ndarray]):
        rows = np.vstack([b[m] for b, m in zip(bases, masks)])
        self.centre, self.scale = rows.mean(axis=0), rows.std(axis=0)
        self.centre[0], self.scale[0] = 0.0, 1.0
        self.scale = np.where(self.scale > 1e-9, self.scale, 1.0)
        self.standard = [(b - self.centre) / self.scale for b in bases]
        self.masks = list(masks)
        self.gram = [x[m].T @ x[m] for x, m in zip(self.standard, masks)]
        self.counts = [int(m.sum()) for m in masks]

    def moments(self, targets: Sequence[np.ndarray], columns: int | None = None) -> list[np.ndarray]:
        """Per execution X_i^T Y_i of the standardised functions (their first `columns`) and the targets."""
        k = columns or len(self.centre)
        return [x[m, :k].T @ y[m] for x, m, y in zip(self.standard, self.masks, targets)]

    def fit(self, indices, moments: Sequence[np.ndarray], weight: float, columns: int | None = None) -> RidgeFit:
        k = columns or len(self.centre)
        gram = sum(self.gram[i][:k, :k] for i in indices)
        moment = sum(moments[i] for i in indices)
        penalty = np.full(k, weight * sum(self.counts[i] for i in indices))
        penalty[0] = 0.0
        coefficients = scipy.linalg.solve(gram + np.diag(penalty), moment, assume_a="sym")
        return RidgeFit(coefficients, self.centre[:k].copy(), self.scale[:k].copy())


def _grouped_folds(groups: Sequence[str], folds: int) -> np.ndarray:
    unique = sorted(set(groups))
    if len(unique) < 2:
        raise ValueError("calibration needs object-free executions of at least 2 different motions")
    order = np.random.default_rng(0).permutation(len(unique))
    fold_of = {unique[j]: k % min(folds, len(unique)) for k, j in enumerate(order)}
    return np.array([fold_of[g] for g in groups])


def _out_of_fold(normal: _Normal, fold: np.ndarray, moments, bases, weight: float, columns=None) -> list[np.ndarray]:
    predictions = [None] * len(moments)
    for k in np.unique(fold):
        train = np.flatnonzero(fold != k)
        fit = normal.fit(train, moments, weight, columns)
        for i in np.flatnonzero(fold == k):
            predictions[i] = fit.predict(bases[i])
    return predictions


def _rms(residuals: Sequence[np.ndarray], masks) -> float:
    return float(np.sqrt(np.mean(np.concatenate([np.square(r[m]).ravel() for r, m in zip(residuals, masks)]))))


@dataclasses.dataclass
class BackgroundPrediction:
    """What the background model expects at each bin of an execution."""

    spectrum_db: np.ndarray  # (T, F + R) dB, the mean of 10 log10 P_f (sliding band, then reference band)
    band_db: np.ndarray  # (T, B + 1) dB, the mean of the whitened band level L_b (the reference band last)
    spread_db: np.ndarray  # (T, B + 1) dB, one standard deviation of L_b


@dataclasses.dataclass
class MotionBackground:
    """The fitted background model of the motion (see the module docstring)."""

    layout: BandLayout
    basis: StateBasis
    trim: int  # largest bins dropped per band
    spectrum_fit: RidgeFit
    band_fit: RidgeFit
    spread_fit: RidgeFit
    spread_floor_db: float = 0.2

    def predict(self, states: MotionStates) -> BackgroundPrediction:
        phi = self.basis(states)
        log_variance = self.spread_fit.predict(phi) - LOG_CHI2_BIAS
        spread = np.maximum(np.exp(0.5 * np.minimum(log_variance, 2 * np.log(MAX_SPREAD_DB))), self.spread_floor_db)
        # A state far outside the calibrated range extrapolates; no bin of an int16 recording lies outside these.
        spectrum = np.clip(self.spectrum_fit.predict(phi), spectrum_db(0.0), MAX_SPECTRUM_DB)
        return BackgroundPrediction(spectrum, self.band_fit.predict(phi), spread)

    @classmethod
    def fit(
        cls,
        states: Sequence[MotionStates],
        power: Sequence[np.ndarray],
        groups: Sequence[str],
        layout: BandLayout = BandLayout(),
        basis: StateBasis = StateBasis(),
        trim: int = 2,
        folds: int = 5,
        masks: Sequence[np.ndarray] | None = None,
    ) -> tuple[MotionBackground, dict]:
        """Fit on object-free executions: per execution its states, powers (T, F) and a motion id (grouping).

        masks: per execution, the bins to fit on (default all). Returns the model and a report:
        the ridge weights chosen and their cross-validated RMS errors (dB), per band the RMS of the
        out-of-fold band residuals (dB), and `out_of_fold`: per execution the BackgroundPrediction
        of a model that did not see its motion (what the detector's threshold is calibrated on).
        """
        masks = [np.ones(len(s), dtype=bool) for s in states] if masks is None else [np.asarray(m) for m in masks]
        if not 0 <= trim < layout.bins_per_band:
            raise ValueError(f"trim must leave bins in a band: 0 <= trim < {layout.bins_per_band}")
        bases = [basis(s) for s in states]
        spectra = [spectrum_db(p) for p in power]
        fold = _grouped_folds(groups, folds)
        normal = _Normal(bases, masks)
        # Stage 1: the spectrum.
        spectrum_errors, spectrum_oof = {}, {}
        moments = normal.moments(spectra)
        for weight in RIDGE_WEIGHTS:
            predictions = _out_of_fold(normal, fold, moments, bases, weight)
            spectrum_oof[weight] = predictions
            spectrum_errors[weight] = _rms([s - p for s, p in zip(spectra, predictions)], masks)
        spectrum_weight = min(spectrum_errors, key=spectrum_errors.get)
        spectrum_fit = normal.fit(range(len(states)), moments, spectrum_weight)
        # Stage 2: band levels whitened by predictions that did not see the motion.
        levels = [band_levels(p, s, layout, trim) for p, s in zip(power, spectrum_oof[spectrum_weight])]
        band_errors, band_oof = {}, {}
        moments = normal.moments(levels)
        for weight in RIDGE_WEIGHTS:
            predictions = _out_of_fold(normal, fold, moments, bases, weight)
            band_oof[weight] = predictions
            band_errors[weight] = _rms([lv - p for lv, p in zip(levels, predictions)], masks)
        band_weight = min(band_errors, key=band_errors.get)
        band_fit = normal.fit(range(len(states)), moments, band_weight)
        residuals = [lv - p for lv, p in zip(levels, band_oof[band_weight])]
        # The spread, of residuals less each execution's mean (a gain, which the detector tracks).
        centred = [r - r[m].mean() for r, m in zip(residuals, masks)]
        log_squared = [np.log(c**2 + 1e-6) for c in centred]
        spread_fit = normal.fit(
            range(len(states)), normal.moments(log_squared, basis.spread_size), 1e-2, basis.spread_size
        )
        model = cls(layout, basis, trim, spectrum_fit, band_fit, spread_fit)
        out_of_fold = []
        for i, phi in enumerate(bases):
            spread = np.maximum(np.exp(0.5 * (spread_fit.predict(phi) - LOG_CHI2_BIAS)), model.spread_floor_db)
            out_of_fold.append(BackgroundPrediction(spectrum_oof[spectrum_weight][i], band_oof[band_weight][i], spread))
        report = {
            "spectrum_ridge_weight": spectrum_weight,
            "spectrum_cv_rms_db": spectrum_errors,
            "band_ridge_weight": band_weight,
            "band_cv_rms_db": band_errors,
            "band_residual_rms_db": np.sqrt(
                np.mean(np.vstack([c[m] for c, m in zip(centred, masks)]) ** 2, axis=0)
            ).tolist(),
            "out_of_fold": out_of_fold,
            "folds": int(len(np.unique(fold))),
        }
        return model, report

    # Storage ----------------------------------------------------------------------------------
    def to_arrays(self) -> dict[str, np.ndarray]:
        arrays = {"background_trim": np.array(self.trim), "background_spread_floor_db": np.array(self.spread_floor_db)}
        for name in ("spectrum", "band", "spread"):
            fit = getattr(self, name + "_fit")
            arrays.update(
                {
                    f"background_{name}_coefficients": fit.coefficients,
                    f"background_{name}_centre": fit.centre,
                    f"background_{name}_scale": fit.scale,
                }
            )
        return arrays

    @classmethod
    def from_arrays(cls, layout: BandLayout, basis: StateBasis, arrays) -> MotionBackground:
        fits = {}
        for name, width, columns in (
            ("spectrum", layout.all_bins, basis.size),
            ("band", layout.levels, basis.size),
            ("spread", layout.levels, basis.spread_size),
        ):
            fit = RidgeFit(
                *(
                    np.asarray(arrays[f"background_{name}_{k}"], dtype=float)
                    for k in ("coefficients", "centre", "scale")
                )
            )
            if (
                fit.coefficients.shape != (columns, width)
                or fit.centre.shape != (columns,)
                or fit.scale.shape != (columns,)
            ):
                raise ValueError(
                    f"background {name} coefficients of shape {fit.coefficients.shape}; the layout and "
                    f"basis need {(columns, width)}"
                )
            fits[name] = fit
        return cls(
            layout,
            basis,
            int(arrays["background_trim"]),
            fits["spectrum"],
            fits["band"],
            fits["spread"],
            float(arrays["background_spread_floor_db"]),
        )


@dataclasses.dataclass
class RehearsedBackground:
    """The per-trajectory option: predictions from rehearsed object-free executions of one trajectory."""

    prediction: BackgroundPrediction

    @classmethod
    def from_executions(
        cls, power: Sequence[np.ndarray], layout: BandLayout = BandLayout(), trim: int = 2, floor_db: float = 0.2
    ) -> RehearsedBackground:
        """From >= 3 executions of one trajectory on the same bins (powers (T, F) each).

        Each execution's band levels are whitened by the mean spectrum of the others (leave one
        out), so that their spread is what a new execution shows; the spread is never below its
        band's median over the bins.
        """
        spectra = np.stack([spectrum_db(p) for p in power])
        n = len(spectra)
        if n < 3:
            raise ValueError("a rehearsed background needs at least 3 object-free executions")
        total = spectra.sum(axis=0)
        levels = np.stack([band_levels(p, (total - s) / (n - 1), layout, trim) for p, s in zip(power, spectra)])
        spread = levels.std(axis=0, ddof=1)
        spread = np.maximum(spread, np.median(spread, axis=0, keepdims=True))
        return cls(BackgroundPrediction(total / n, levels.mean(axis=0), np.maximum(spread, floor_db)))

    def predict(self, states: MotionStates) -> BackgroundPrediction:
        if len(states) != len(self.prediction.band_db):
            raise ValueError(f"the rehearsal has {len(self.prediction.band_db)} bins, this execution {len(states)}")
        return self.prediction
