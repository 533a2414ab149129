"""Hearing a slide on any motion: the causal, streaming slip detector.

One `StreamingSlipDetector` listens to one execution: audio chunks fed by their sample index,
the executed motion's state on the 2 ms bins (`motion_state.MotionStates`, with the demand
ratios of the objects on the tray), a background prediction for those bins (from
`background.MotionBackground`, or the per-trajectory `RehearsedBackground`) and the calibration's
normalisation and threshold (`calibration.Calibration`). Per bin i, in time order:

1. Band levels. The frame's 100 Hz bins (10 ms Hann window ending 2 ms after the bin) are
   whitened by the background's predicted spectrum and averaged per band without the largest
   `trim` bins (a whine is a tone, a slide is broadband): L_b(i), dB (`background.band_levels`).
2. Level tracking. A gain change of the microphone moves every L_b by the same number of dB, and
   so does a motion the model predicts a little too loud or too quiet. The detector tracks the
   offset g(i): a robust, precision-weighted running mean of L_b - c_b, its first bins averaged
   and then forgotten with time constant `tracking_quiet_s` where no object can slide (every
   demand ratio below `gate_ratio`: the arm at rest before the motion, cruising) and
   `tracking_open_s` where one can, held while a candidate is confirmed, starting from the
   session's estimate (`GainEstimate`, carried from one execution to the next). It moves exactly
   with a constant gain change, so z_b = (L_b - c_b - g) / sigma_b does not: the score is
   gain-invariant.
3. Evidence. A slide of slip-to-background ratio SBR_b raises band b by about 4.34 SBR_b dB; its
   spectrum is not known, so the evidence is the largest of three matched sums w . z, for a white,
   a pink and a blue slide (w_b in proportion to the slide's power over the predicted background's
   in band b, over sigma_b; `combination` 'matched'), or the plain mean of z ('mean'); then
   normalised to zero mean and unit spread over object-free operation of motions the model had
   not seen (calibration): e(i).
4. Accumulation. A CUSUM, C(i) = max(0, C(i-1) + min(e, cap) - k): a slide is sustained friction
   noise, so its evidence adds up bin after bin, while a transient's is capped per bin. The alarm
   is C >= h (h: the largest C over the calibration's object-free executions, plus a margin).
5. Confirmation: for `confirm_s` after the alarm (less where the demand falls below
   `kinetic_fraction` of its value, when a slide may stop), the capped evidence of the second
   half must keep coming at the drift rate on average: a burst not tied to the motion stops,
   a slide the motion drives goes on.
6. The onset. The change point of the evidence around the excursion (the split into a before and
   an after of the most different means); with onset_method 'ramp' the excess power's rise after
   it, c + A max(0, t - t0), extrapolated back to t0 (a slide's sound follows its sliding speed,
   which grows from zero at the breakaway); where a breakaway transient (a bin of evidence >=
   `transient_evidence`) precedes it by up to the search window, that transient.
7. Checks, each of which rejects the excursion (C back to 0, listening goes on):
   - plausibility gate: some object's demand ratio ||t|| / (mu_s s) reaches `gate_ratio` at the
     onset or within `gate_window_s` after it (the onset is moved there: a slide cannot start
     where the motion does not demand the friction);
   - impulsiveness: the largest 2 ms share of the excess energy in the sliding band from onset to
     decision stays below `max_impulsiveness` (a knock's sits in one or two 2 ms bins);
   - decay: the excess's median falls by at most `max_decay_db` from the first to the last third
     of onset to decision (a knock's ringing decays; a slide's noise does not while it slides).
8. The event (`HeardSlip`): the onset, the object with the highest demand ratio there and every
   object's ratio (alpha = that ratio), its centroid's speed, and a confidence in [0, 1]: the
   product of 1 - exp(-C / h), the gate's margin sqrt(min(1, (ratio - gate) / 0.2)), one minus the
   impulsiveness and min(1, sustain / 2), halved where the level rests on fewer than
   `min_tracked_bins` bins. It is a ranking of how clear the evidence was, not a probability.

Times are s from the motion start; bins every 2 ms on the controller's grid.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from tray_transport.hearing.band_features import BandLayout, BinFeatures, FrameStream, frame_ends
from tray_transport.hearing.detector_settings import DetectorSettings, GainEstimate, HeardSlip, Normalisation
from tray_transport.hearing.evidence_scorer import ExecutionScorer
from tray_transport.hearing.motion_background import BackgroundPrediction
from tray_transport.hearing.motion_state import MotionStates
from tray_transport.hearing.onset_location import (
    band_contrast,
    change_point,
    excess_decay,
    expected_band_energy,
    ramp_start,
)


@dataclasses.dataclass
class _Candidate:
    onset_bin: int
    alarm_bin: int
    confirm_until: int  # last bin of the confirmation
    impulsiveness: float
    evidence: list[float] = dataclasses.field(default_factory=list)


class StreamingSlipDetector:
    """Listens to one execution (see the module docstring); `feed` chunks, read `event`."""

    def __init__(
        self,
        states: MotionStates,
        prediction: BackgroundPrediction,
        layout: BandLayout,
        trim: int,
        normalisation: Normalisation,
        sample_rate: int,
        motion_start_index: int,
        settings: DetectorSettings = DetectorSettings(),
        gain_prior: GainEstimate = GainEstimate(),
    ):
        """states: the bins (with the objects' demand ratios); motion_start_index: the audio sample
        index (of the stream fed) at the motion start."""
        if states.demand_ratios is None:
            raise ValueError("the motion states carry no demand ratios: set the objects on the tray")
        self.states, self.settings, self.sample_rate = states, settings, int(sample_rate)
        self.scorer = ExecutionScorer(states, prediction, layout, trim, settings, normalisation, gain_prior)
        self.frames = FrameStream(
            layout, sample_rate, frame_ends(states.times, motion_start_index, sample_rate, layout)
        )
        self._expected_energy = expected_band_energy(prediction, layout)
        self._recent = np.zeros(len(states))
        self._candidate: _Candidate | None = None
        self.event: HeardSlip | None = None
        self.rejected: list[tuple[float, str]] = []  # (onset s, why) of excursions that were not slides
        offset_bins = int(round(settings.onset_offset_s / layout.bin_s))
        self._onset_offset_bins = offset_bins
        self._search_bins = int(round(settings.onset_search_s / layout.bin_s))
        self._ramp_bins = int(round(settings.ramp_window_s / layout.bin_s))
        self._transient_bins = int(round(0.01 / layout.bin_s))  # a transient within 10 ms after the change point
        self._transient_offset_bins = int(round(settings.transient_offset_s / layout.bin_s))
        self._ramp_back_bins = int(round(settings.ramp_back_s / layout.bin_s))
        self._gate_bins = int(round(settings.gate_window_s / layout.bin_s))
        self._confirm_bins = int(round(settings.confirm_s / layout.bin_s))
        self._min_confirm_bins = int(round(settings.min_confirm_s / layout.bin_s))

    @property
    def done(self) -> bool:
        """An event was heard, or every bin has been scored."""
        return self.event is not None or self.frames.done

    def feed(self, first_sample_index: int, samples) -> HeardSlip | None:
        """Add a chunk (sample index of its first frame, samples of one channel); returns the event when decided."""
        if self.done:
            return None
        return self._process(self.frames.feed(first_sample_index, samples))

    def finish(self) -> HeardSlip | None:
        """The execution's audio is over: score what is left as if silence followed."""
        if self.done:
            return self.event
        return self._process(self.frames.flush(), final=True)

    def _process(self, features: BinFeatures, final: bool = False) -> HeardSlip | None:
        if len(features.bins) == 0:
            return self.event
        levels = self.scorer.levels(features)
        self._recent[features.bins] = features.recent_energy
        for row, i in enumerate(features.bins):
            evidence = self.scorer.step(int(i), levels[row])
            self._decide(int(i), evidence)
            if self.event is not None:
                break
        if final and self.event is None and self._candidate is not None:
            self._conclude(self._candidate, int(features.bins[-1]))
        return self.event

    def _decide(self, i: int, evidence: float) -> None:
        scorer = self.scorer
        candidate = self._candidate
        if candidate is not None:
            candidate.evidence.append(evidence)
            if i >= candidate.confirm_until:
                self._conclude(candidate, i)
            return
        if not scorer.listened[i] or scorer.cusum < scorer.normalisation.threshold or scorer.excursion_start is None:
            return
        start = scorer.excursion_start
        self._candidate = _Candidate(start, i, self._confirmation_end(start, i), 0.0)
        scorer.held = True
        if self._candidate.confirm_until <= i:
            self._conclude(self._candidate, i)

    def _onset(self, start: int, end: int) -> int:
        """The onset of a confirmed excursion (CUSUM start `start`, decided at `end`), bins.

        The change point of the evidence (`onset_location.change_point`); with onset_method 'ramp', the rise of
        the excess power after it extrapolated back to zero (a slide's sound follows its sliding
        speed, which grows from zero at the breakaway); and where a breakaway transient (one
        bin of evidence >= transient_evidence) lies between the search's start and 10 ms after
        the change point, that transient. Moved by onset_offset_s.
        """
        settings = self.settings
        first_listened = int(np.flatnonzero(self.scorer.listened)[0])
        low = max(first_listened, start - self._search_bins)
        split = change_point(self.scorer.record.evidence, low, end, settings.evidence_cap)
        onset = split
        if settings.onset_method == "ramp":
            onset = ramp_start(
                self.scorer.record.excess_db,
                max(low, split - self._ramp_back_bins),
                split,
                min(end, split + self._ramp_bins),
            )
        if settings.transient_evidence > 0.0:
            evidence = self.scorer.record.evidence[low : min(end, split + self._transient_bins) + 1]
            marks = np.flatnonzero(evidence >= settings.transient_evidence)
            if len(marks):
                onset = low + int(marks[0]) + self._transient_offset_bins
        return int(np.clip(onset + self._onset_offset_bins, first_listened, end))

    def _confirmation_end(self, onset: int, alarm: int) -> int:
        """The last bin of the confirmation: confirm_s after the alarm, sooner where the demand falls."""
        ratios = self.states.max_demand_ratio
        last = min(len(ratios) - 1, alarm + self._confirm_bins)
        if self.settings.kinetic_fraction > 0.0 and np.isfinite(ratios[onset]):
            falling = np.flatnonzero(ratios[alarm : last + 1] < self.settings.kinetic_fraction * ratios[onset])
            if len(falling):
                last = alarm + max(int(falling[0]), self._min_confirm_bins)
        end_of_listening = int(np.flatnonzero(self.scorer.listened)[-1])
        return min(last, end_of_listening)

    def _impulsiveness(self, start: int, end: int) -> float:
        gain = 10.0 ** (self.scorer.gain / 10.0)
        excess = np.maximum(0.0, self._recent[start : end + 1] - gain * self._expected_energy[start : end + 1])
        total = float(excess.sum())
        return float(excess.max() / total) if total > 0.0 else 0.0

    def _conclude(self, candidate: _Candidate, i: int) -> None:
        settings, scorer = self.settings, self.scorer
        self._candidate = None
        scorer.held = False
        drift = settings.cusum_drift
        # The second half of the confirmation, each bin's evidence capped: a burst that has stopped
        # does not count for its loud start.
        late = np.minimum(candidate.evidence[len(candidate.evidence) // 2 :], settings.evidence_cap)
        sustain = float(np.mean(late)) / drift if len(late) and drift > 0 else math.inf
        if candidate.evidence and sustain < 1.0:
            self._reject(
                candidate.onset_bin, f"not sustained: evidence {sustain:.2f} x the drift after the alarm (a burst)"
            )
            return
        states = self.states
        onset = self._onset(candidate.onset_bin, i)
        window = states.max_demand_ratio[onset : min(len(states), onset + self._gate_bins + 1)]
        open_bins = np.flatnonzero(window >= settings.gate_ratio)
        if len(open_bins) == 0:
            self._reject(onset, "gate: no object's demand could make it slide there")
            return
        onset += int(open_bins[0])  # a slide starts no earlier than the demand allows
        candidate.impulsiveness = self._impulsiveness(onset, i)
        if candidate.impulsiveness > settings.max_impulsiveness:
            self._reject(onset, f"impulsive: {candidate.impulsiveness:.2f} of its energy in one 2 ms bin (a knock)")
            return
        decay = excess_decay(scorer.record.excess_db, onset, i)
        if decay > settings.max_decay_db:
            self._reject(onset, f"decaying: its excess fell {decay:.1f} dB from onset to decision (a knock ringing)")
            return
        reference, sliding = band_contrast(scorer.record, onset, i)
        if reference > settings.max_reference_z and reference > settings.reference_fraction * sliding:
            self._reject(
                onset,
                f"broadband: {reference:.1f} spreads above the background below the sliding band "
                f"too ({sliding:.1f} in it), not friction noise (a burst)",
            )
            return
        ratios = states.demand_ratios[onset]
        worst = int(np.argmax(ratios))
        threshold = scorer.normalisation.threshold
        score = scorer.cusum / threshold
        gate = (
            float(np.clip((ratios[worst] - settings.gate_ratio) / 0.2, 0.0, 1.0)) if np.isfinite(ratios[worst]) else 1.0
        )
        confidence = (1.0 - math.exp(-score)) * math.sqrt(gate) * (1.0 - candidate.impulsiveness)
        confidence *= min(1.0, sustain / 2.0) if math.isfinite(sustain) else 1.0
        tracked = scorer.tracked_bins >= settings.min_tracked_bins
        if not tracked:
            confidence *= 0.5
        self.event = HeardSlip(
            onset_s=float(states.times[onset]),
            decided_s=float(states.times[i]),
            object_name=states.object_names[worst],
            alpha=float(ratios[worst]),
            speed=float(states.centroid_speeds[onset, worst]),
            demand_ratios={name: float(r) for name, r in zip(states.object_names, ratios)},
            confidence=float(np.clip(confidence, 0.0, 1.0)),
            score=float(score),
            impulsiveness=candidate.impulsiveness,
            sustain=sustain if math.isfinite(sustain) else 0.0,
            gain_db=float(scorer.record.gain_db[onset]),
            gain_tracked=tracked,
        )

    def _reject(self, onset: int, why: str) -> None:
        self.rejected.append((float(self.states.times[onset]), why))
        self.scorer.reset_excursion()
