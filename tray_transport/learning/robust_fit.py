"""Robust statistics of the safe alpha fit (learning.safe_alpha): a monotone Huber fit on knots and
kernel-weighted local quantiles and spreads of the onsets about each knot.

Speeds in m/s, alpha dimensionless. Every function is vectorised over the samples.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import lsq_linear

CURVE_STEP = 0.01  # m/s between the published curve's samples (and the supported range's search grid)


def hat_basis(knots: np.ndarray, speeds: np.ndarray) -> np.ndarray:
    """(N, K) piecewise-linear interpolation weights of speeds on knots (flat beyond the ends)."""
    basis = np.zeros((len(speeds), len(knots)))
    clipped = np.clip(speeds, knots[0], knots[-1])
    upper = np.clip(np.searchsorted(knots, clipped, side="right"), 1, len(knots) - 1)
    lower = upper - 1
    width = knots[upper] - knots[lower]
    weight = (clipped - knots[lower]) / width
    rows = np.arange(len(speeds))
    basis[rows, lower] = 1.0 - weight
    basis[rows, upper] += weight
    return basis


def monotone_fit(
    speeds: np.ndarray,
    alphas: np.ndarray,
    knots: np.ndarray,
    smoothing: float,
    huber: float,
    iterations: int = 8,
    upper: float = 1.0,
    weights: np.ndarray | None = None,
) -> np.ndarray:
    """Knot values of the non-increasing piecewise-linear curve nearest (speeds, alphas), Huber loss.

    Parametrised as c_k = c_0 - sum_{i <= k} d_i with 0 <= d_i and c_0 <= upper, so that lsq_linear's
    bounds alone make it monotone; iteratively reweighted for the Huber loss. weights: per sample
    (relative, e.g. inverse variances), default equal.
    """
    speeds, alphas = np.asarray(speeds, float), np.asarray(alphas, float)
    prior = np.ones(len(speeds)) if weights is None else np.asarray(weights, float) / np.max(weights)
    k = len(knots)
    to_values = np.tril(-np.ones((k, k)), 0)
    to_values[:, 0] = 1.0  # c = T x, x = (c_0, d_1..d_{k-1})
    basis = hat_basis(knots, speeds) @ to_values
    second = (np.diff(np.eye(k), 2, axis=0) @ to_values) if k >= 3 else np.zeros((0, k))
    lower_bounds = np.zeros(k)
    lower_bounds[0] = -np.inf
    upper_bounds = np.full(k, np.inf)
    upper_bounds[0] = upper
    weights = np.ones(len(speeds))
    regular = math.sqrt(smoothing * max(float(prior.sum()), 1.0))
    x = None
    for _ in range(iterations):
        root = np.sqrt(weights * prior)[:, None]
        matrix = np.vstack([basis * root, regular * second])
        target = np.concatenate([alphas * root[:, 0], np.zeros(len(second))])
        x = lsq_linear(matrix, target, bounds=(lower_bounds, upper_bounds), method="bvls").x
        residual = np.abs(basis @ x - alphas)
        new = np.where(residual <= huber, 1.0, huber / np.maximum(residual, 1e-12))
        if np.allclose(new, weights, atol=1e-4):
            break
        weights = new
    return to_values @ x


def weighted_median(values: np.ndarray, weights: np.ndarray) -> float:
    """The weighted median of values (weights >= 0, not all 0)."""
    order = np.argsort(values)
    cumulative = np.cumsum(weights[order])
    return float(values[order][min(np.searchsorted(cumulative, 0.5 * cumulative[-1]), len(values) - 1)])


def local_quantile(
    speeds: np.ndarray,
    values: np.ndarray,
    knots: np.ndarray,
    bandwidth: float,
    quantile: float,
    min_weight: float = 3.0,
    sample_weights: np.ndarray | None = None,
) -> np.ndarray:
    """The Gaussian-kernel-weighted `quantile` of values (the onsets' residuals) about each knot (bandwidth
    m/s), each sample also weighted by `sample_weights` (in (0, 1]); +inf where fewer than `min_weight`
    samples' worth of weight are near a knot."""
    order = np.argsort(values)
    sorted_alphas = values[order]
    extra = np.ones(len(values)) if sample_weights is None else np.asarray(sample_weights, float)[order]
    out = np.full(len(knots), np.inf)
    for k, knot in enumerate(knots):
        weights = extra * np.exp(-0.5 * ((speeds[order] - knot) / bandwidth) ** 2)
        total = weights.sum()
        if total < min_weight:
            continue
        cumulative = np.cumsum(weights)
        out[k] = float(sorted_alphas[min(np.searchsorted(cumulative, quantile * total), len(values) - 1)])
    return out


def local_spread(
    speeds: np.ndarray,
    residuals: np.ndarray,
    knots: np.ndarray,
    bandwidth: float,
    min_weight: float = 5.0,
    sample_weights: np.ndarray | None = None,
) -> np.ndarray:
    """Robust sd of the residuals below their centre about each knot: 1.4826 * the Gaussian-kernel-weighted
    median of (centre - r) over the residuals r below the weighted median centre, within `bandwidth` m/s
    (each sample also weighted by `sample_weights`).

    Only the lower half counts: onsets are upper bounds whose excess over alpha (a demand that rose within
    a vibration period) lies above the fit and says nothing about how far below it alpha may be; for
    symmetric scatter it is the usual MAD. Where fewer than `min_weight` samples' worth of weight are
    near a knot, the spread of all of them (false alarms do not widen it: the median ignores them).
    """
    extra = np.ones(len(residuals)) if sample_weights is None else np.asarray(sample_weights, float)

    def lower_spread(weights: np.ndarray) -> float:
        centre = weighted_median(residuals, weights)
        below = residuals <= centre
        if weights[below].sum() <= 0.0:
            return 0.0
        return 1.4826 * weighted_median(centre - residuals[below], weights[below])

    overall = lower_spread(extra)
    out = np.empty(len(knots))
    for k, knot in enumerate(knots):
        weights = extra * np.exp(-0.5 * ((speeds - knot) / bandwidth) ** 2)
        out[k] = overall if weights.sum() < min_weight else lower_spread(weights)
    return out


def supported_top(speeds: np.ndarray, weights: np.ndarray, bandwidth: float, min_support: float) -> float:
    """The fastest speed (m/s, not above the fastest onset) with at least `min_support` onsets' worth of
    weight within a half-Gaussian `bandwidth` below it: the top of the trained range."""
    grid = np.arange(float(speeds.max()), -1e-9, -CURVE_STEP)
    for v in grid:
        behind = speeds <= v
        support = np.sum(weights[behind] * np.exp(-0.5 * ((v - speeds[behind]) / bandwidth) ** 2))
        if support >= min_support:
            return float(v)
    return float(speeds.max())
