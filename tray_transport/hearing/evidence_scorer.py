"""Steps 1-4 of the slip detector (see `slip_detector`): band levels, level tracking, evidence, CUSUM.

One `ExecutionScorer` scores the 2 ms bins of one execution in time order, without decisions;
calibration runs it over object-free executions to set the normalisation and the threshold.
"""

from __future__ import annotations

import numpy as np

from tray_transport.hearing.band_features import BandLayout, BinFeatures
from tray_transport.hearing.detector_settings import BinRecord, DetectorSettings, GainEstimate, Normalisation
from tray_transport.hearing.motion_background import BackgroundPrediction, band_levels
from tray_transport.hearing.motion_state import MotionStates


class ExecutionScorer:
    """Steps 1-4 of the module docstring over the bins of one execution, bin by bin (no decisions)."""

    def __init__(
        self,
        states: MotionStates,
        prediction: BackgroundPrediction,
        layout: BandLayout,
        trim: int,
        settings: DetectorSettings,
        normalisation: Normalisation | None,
        gain_prior: GainEstimate,
    ):
        self.states, self.prediction, self.layout, self.trim = states, prediction, layout, trim
        self.settings, self.normalisation = settings, normalisation
        n = len(states)
        self.quiet = states.max_demand_ratio < settings.gate_ratio  # no slide possible: the gain is tracked there
        self.listened = (states.times >= 0.0) & (states.times <= states.duration + settings.listen_tail_s)
        self._bands = layout.bands
        self._has_reference = layout.reference_bins > 0
        self._precision = 1.0 / prediction.spread_db[:, : layout.bands] ** 2
        self._prior_bins = min(gain_prior.bins, settings.gain_prior_bins)  # the session's evidence, capped
        self.gain = gain_prior.gain_db
        self.tracked_bins = 0
        self.held = False  # set by the detector while it confirms a candidate
        self._weights = self._matched_weights(prediction, layout) if settings.combination == "matched" else None
        self._rate_quiet = layout.bin_s / settings.tracking_quiet_s if settings.tracking_quiet_s > 0 else 0.0
        self._rate_open = layout.bin_s / settings.tracking_open_s if settings.tracking_open_s > 0 else 0.0
        self.record = BinRecord(np.full(n, np.nan), np.zeros(n), np.zeros(n), np.full(n, np.nan), np.full(n, np.nan))
        self.raw_mean_z = np.full(n, np.nan)
        self.cusum = 0.0
        self.excursion_start: int | None = None
        self.frozen = False  # the tracker is frozen during an excursion

    def levels(self, features: BinFeatures) -> np.ndarray:
        """(n, B) band levels of the bins in `features`."""
        return band_levels(features.power, self.prediction.spectrum_db[features.bins], self.layout, self.trim)

    def step(self, i: int, level: np.ndarray) -> float:
        """Bin i's evidence (its band levels, dB), the tracker and the CUSUM updated; returns e(i)."""
        settings = self.settings
        bands = self._bands
        mean, spread = self.prediction.band_db[i], self.prediction.spread_db[i]
        offset_all = level - mean
        offset, spread_all, spread = offset_all[:bands], spread, spread[:bands]
        rate = self._rate_quiet if self.quiet[i] else self._rate_open
        if rate > 0.0 and not self.held and not self._excursion_under_way():
            # A robust running mean of the band offsets: its first bins averaged, then exponentially forgotten.
            precision = self._precision[i]
            clipped = offset - self.gain
            if self.tracked_bins or self._prior_bins:  # the first estimate, without a prior, is not clipped
                clipped = np.clip(clipped, -settings.tracking_clip * spread, settings.tracking_clip * spread)
            self.tracked_bins += 1
            rate = max(rate, 1.0 / (self.tracked_bins + self._prior_bins))
            self.gain += rate * float(np.sum(precision * clipped) / np.sum(precision))
        z = (offset - self.gain) / spread
        if self._has_reference:
            self.record.reference_z[i] = (offset_all[bands] - self.gain) / spread_all[bands]
        precision = self._precision[i]
        self.record.excess_db[i] = float(np.sum(precision * (offset - self.gain)) / np.sum(precision))
        raw = float(np.mean(z)) if self._weights is None else float(np.max(self._weights[i] @ z))
        self.raw_mean_z[i] = raw
        self.record.gain_db[i] = self.gain
        if self.normalisation is None:
            return raw
        evidence = (raw - self.normalisation.mean) / self.normalisation.spread
        self.record.evidence[i] = evidence
        if self.listened[i]:
            previous = self.cusum
            self.cusum = max(0.0, self.cusum + min(evidence, settings.evidence_cap) - settings.cusum_drift)
            if previous == 0.0 and self.cusum > 0.0:
                self.excursion_start = i
            elif self.cusum == 0.0:
                self.excursion_start = None
        self.record.cusum[i] = self.cusum
        return evidence

    @staticmethod
    def _matched_weights(prediction: BackgroundPrediction, layout: BandLayout) -> np.ndarray:
        """(T, 3, B) unit weights of the bands' z-scores matched to a slide of a white, pink (-3 dB/octave) and
        blue (+3 dB/octave) spectrum: a small slide raises band b by ~ 4.34 SBR_b dB, SBR_b in proportion
        to the slide's power there over the background's, so z_b by that over sigma_b."""
        f = layout.frequency_bins
        background = (
            (10.0 ** (prediction.spectrum_db[:, :f] / 10.0))
            .reshape(len(prediction.spectrum_db), layout.bands, layout.bins_per_band)
            .sum(axis=2)
        )
        centres = layout.frequencies().reshape(layout.bands, layout.bins_per_band).mean(axis=1)
        shapes = np.stack([np.ones(layout.bands), centres[0] / centres, centres / centres[0]])  # white, pink, blue
        weights = shapes[None, :, :] / background[:, None, :] / prediction.spread_db[:, None, : layout.bands]
        return weights / np.linalg.norm(weights, axis=2, keepdims=True)

    def _excursion_under_way(self) -> bool:
        """The tracker holds still while evidence builds up (a quarter of the threshold)."""
        return (
            self.normalisation is not None and self.cusum > self.settings.freeze_fraction * self.normalisation.threshold
        )

    def reset_excursion(self) -> None:
        self.cusum, self.excursion_start = 0.0, None

    def gain_estimate(self) -> GainEstimate:
        """This execution's own gain evidence (without the prior), for the session."""
        return GainEstimate(self.gain, float(self.tracked_bins))
