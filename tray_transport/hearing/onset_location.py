"""Where a confirmed excursion of slip evidence began, and what it sounded like from there.

Each works on one execution's per-bin records (2 ms bins, `detector_settings.BinRecord`) over a
window of bin indices: the change point of the evidence and the ramp start (the onset, a bin
index), the decay of the excess and the reference band's contrast (the checks that tell a knock
or a burst from a slide). The slip detector (`slip_detector`) calls them once a CUSUM excursion
has been confirmed.
"""

from __future__ import annotations

import math

import numpy as np

from tray_transport.hearing.band_features import BandLayout
from tray_transport.hearing.detector_settings import BinRecord
from tray_transport.hearing.motion_background import BackgroundPrediction


def change_point(evidence: np.ndarray, low: int, end: int, cap: float) -> int:
    """The split of the evidence (normalised units, clipped to +-cap) over bins [low, end] into a before
    and an after of the most different means (after higher): the first bin of the after."""
    x = np.clip(np.nan_to_num(evidence[low : end + 1]), -cap, cap)
    n = len(x)
    split = low
    if n >= 4:
        cumulative = np.concatenate([[0.0], np.cumsum(x)])
        k = np.arange(2, n - 1)  # before: x[:k], after: x[k:], two bins each at least
        before, after = cumulative[k] / k, (cumulative[n] - cumulative[k]) / (n - k)
        gain = np.where(after > before, k * (n - k) / n * (after - before) ** 2, -1.0)
        if np.max(gain) > 0.0:
            split = low + int(k[np.argmax(gain)])
    return split


def ramp_start(excess_db: np.ndarray, low: int, split: int, end: int) -> int:
    """t0 (a bin in [low, split]) of the excess power ratio R = 10^(excess/10) - 1 ~ c + A max(0, t - t0),
    least squares over bins [low, end] with A > 0 (a slide's sound follows its sliding speed, which grows
    from zero at the breakaway). R is clipped to twice its 80th percentile there, so that a transient does
    not pull the fit. `excess_db`: the precision-weighted band excess over the background, dB, per bin."""
    excess = np.nan_to_num(excess_db[low : end + 1])
    ratio = 10.0 ** (excess / 10.0) - 1.0
    ratio = np.minimum(ratio, 2.0 * max(float(np.percentile(ratio, 80)), 0.1))
    n = len(ratio)
    index = np.arange(n, dtype=float)
    best, best_error = split, math.inf
    ones = np.ones(n)
    for t0 in range(0, split - low + 1):
        ramp = np.maximum(0.0, index - t0 + 0.5)
        design = np.column_stack([ones, ramp])
        coefficients, *_ = np.linalg.lstsq(design, ratio, rcond=None)
        if coefficients[1] <= 0.0:
            continue
        error = float(np.sum((ratio - design @ coefficients) ** 2))
        if error < best_error:
            best, best_error = low + t0, error
    return best


def excess_decay(excess_db: np.ndarray, start: int, end: int) -> float:
    """dB the excess's median falls from the first to the last third of bins [start, end] (a knock's
    ringing decays; a slide's noise does not while it slides)."""
    excess = excess_db[start : end + 1]
    third = len(excess) // 3
    if third < 2:
        return 0.0
    return float(np.median(excess[:third]) - np.median(excess[-third:]))


def band_contrast(record: BinRecord, start: int, end: int) -> tuple[float, float]:
    """Median z of the reference band and of the sliding band's evidence over bins [start, end] (medians: a
    breakaway click, broadband but over within a few ms, does not make a slide broadband); -inf, 0 without
    a reference band."""
    reference = record.reference_z[start : end + 1]
    if not np.any(np.isfinite(reference)):
        return -math.inf, 0.0
    return float(np.nanmedian(reference)), float(np.nanmedian(record.evidence[start : end + 1]))


def expected_band_energy(prediction: BackgroundPrediction, layout: BandLayout) -> np.ndarray:
    """(T,) expected background power in the sliding band, full scale^2 (the mean of an exponential is
    e^gamma times the exponential of its mean log)."""
    spectrum = prediction.spectrum_db[:, : layout.frequency_bins]
    return np.sum(10.0 ** (spectrum / 10.0), axis=1) * math.exp(0.5772156649)


def withstood(ratios: np.ndarray, speeds: np.ndarray, first: int, last: int, onset: int, margin: float) -> np.ndarray:
    """Per object (columns), whether it held at an earlier bin in [first, last] of the motion at a demand ratio
    at least (1 + margin) times its ratio at `onset` and a centroid speed at least its speed there.

    Before its first slide an object held at every bin, and alpha(v) does not increase with speed (vibration
    grows with it): having held at (r', v'), it holds at (r, v) for every r <= r', v <= v' (alpha(v) >=
    alpha(v') >= r' >= r), so its first slide cannot start there. ratios, speeds: (T, m); +inf ratios
    (lifted) never count as held."""
    if last < first:
        return np.zeros(ratios.shape[1], dtype=bool)
    before_r, before_v = ratios[first : last + 1], speeds[first : last + 1]
    here_r, here_v = ratios[onset], speeds[onset]
    held = np.isfinite(before_r) & (before_r >= (1.0 + margin) * here_r) & (before_v >= here_v)
    return held.any(axis=0) & np.isfinite(here_r)


def full_demand_bins(ratios: np.ndarray, first: int, onset: int) -> np.ndarray:
    """Per object (columns), the first bin in [first, onset) where its demand ratio reached 1, or -1.

    alpha <= 1 (the friction in use never exceeds the static coefficient), so no object holds there:
    its first slide began at that bin at the latest. +inf ratios (lifted) count too."""
    if onset <= first:
        return np.full(ratios.shape[1], -1)
    before = ratios[first:onset] >= 1.0
    reached = before.any(axis=0)
    return np.where(reached, first + np.argmax(before, axis=0), -1)


def slide_onset(record, first_listened: int, start: int, end: int, settings, bin_s: float) -> int:
    """The onset (a bin) of a confirmed excursion of the detector's `record` (BinRecord; CUSUM start `start`,
    decided at `end`; DetectorSettings `settings`; bins of `bin_s` s).

    The change point of the evidence (`change_point`), looked for from onset_search_s before `start`; with
    onset_method 'ramp', the rise of the excess power after it extrapolated back to zero (`ramp_start`: a
    slide's sound follows its sliding speed, which grows from zero at the breakaway); and where a breakaway
    transient (one bin of evidence >= transient_evidence) lies between the search's start and 10 ms after the
    change point, that transient (moved by transient_offset_s). Then moved by onset_offset_s.
    """

    def bins(seconds: float) -> int:
        return int(round(seconds / bin_s))

    low = max(first_listened, start - bins(settings.onset_search_s))
    split = change_point(record.evidence, low, end, settings.evidence_cap)
    onset = split
    if settings.onset_method == "ramp":
        onset = ramp_start(
            record.excess_db,
            max(low, split - bins(settings.ramp_back_s)),
            split,
            min(end, split + bins(settings.ramp_window_s)),
        )
    if settings.transient_evidence > 0.0:
        evidence = record.evidence[low : min(end, split + bins(0.01)) + 1]
        marks = np.flatnonzero(evidence >= settings.transient_evidence)
        if len(marks):
            onset = low + int(marks[0]) + bins(settings.transient_offset_s)
    return int(np.clip(onset + bins(settings.onset_offset_s), first_listened, end))
