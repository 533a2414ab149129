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
   `kinetic_fraction` of its value, when a slide may stop: a slide brakes only once the demand is
   below mu_k / mu_s of its onset value, and kinetic_fraction is a lower bound on that ratio, 0.6
   against the simulator's 0.8, so a burst that a falling demand would otherwise excuse early is
   still asked to go on), the capped evidence of the second half must keep coming at the drift
   rate on average: a burst not tied to the motion stops, a slide the motion drives goes on.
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
     of onset to decision (a knock's ringing decays; a slide's noise does not while it slides);
   - broadband: the reference band below the sliding band is not as loud (median z above
     `max_reference_z`: a burst; friction noise is heard above the arm's band);
   - withstood: the sliding object is one that did not hold earlier in the motion at a demand ratio
     `withstood_margin` higher and as high a speed (alpha does not grow with speed), the one of
     those with the highest ratio at the onset;
   - latest breakaway: alpha <= 1, so an object whose demand ratio reached 1 slid there at the
     latest. An onset more than `late_tolerance_s` after that is kept, moved back there, only if
     the evidence since averages `late_evidence` x the drift (the slide sounded before the CUSUM
     confirmed it); else, where no other object may be sliding, it is rejected as late.
8. Persistence: a slide the motion drives goes on while the demand does (the tray physics' slip
   episodes last hundreds of ms), a burst not tied to the motion stops. So the event waits until
   `persist_s` after the alarm (sooner where the demand falls below `kinetic_fraction` of its
   onset value, when a slide may stop) and asks that the capped evidence of the last
   `persist_window_s` still come at `persist_fraction` of the drift on average; else the excursion
   is rejected as stopped.
9. The event (`HeardSlip`): the onset, the object with the highest demand ratio there and every
   object's ratio (alpha = that ratio), its centroid's speed, and a confidence in [0, 1]: the
   product of 1 - exp(-C / h), the gate's margin sqrt(min(1, (ratio - gate) / 0.2)), one minus the
   impulsiveness, min(1, sustain / 2) and min(1, persistence), halved where the level rests on fewer
   than `min_tracked_bins` bins. It is a ranking of how clear the evidence was, not a probability.
   Its onset is back-dated; `decided_s` is when it was decided (up to persist_s after the alarm).

Times are s from the motion start; bins every 2 ms on the controller's grid.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from tray_transport.hearing.band_features import BandLayout, BinFeatures, FrameStream, frame_ends
from tray_transport.hearing.detector_settings import DetectorSettings, GainEstimate, HeardSlip, Normalisation
from tray_transport.hearing.evidence_scorer import ExecutionScorer
from tray_transport.hearing.motion_background import BackgroundPrediction
from tray_transport.hearing.motion_state import MotionStates
from tray_transport.hearing.onset_location import expected_band_energy, slide_onset, withstood
from tray_transport.hearing.slide_checks import (
    evidence_rate,
    heard_slip,
    impulsiveness,
    knock_or_burst,
    latest_breakaway,
)


@dataclasses.dataclass
class _Candidate:
    onset_bin: int
    alarm_bin: int
    confirm_until: int  # last bin of the confirmation
    impulsiveness: float
    evidence: list[float] = dataclasses.field(default_factory=list)
    heard: HeardSlip | None = None  # confirmed, waiting for persist_until
    heard_bin: int = -1  # its onset, bins
    persist_until: int = -1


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
        self._search_bins = int(round(settings.onset_search_s / layout.bin_s))
        self._gate_bins = int(round(settings.gate_window_s / layout.bin_s))
        self._confirm_bins = int(round(settings.confirm_s / layout.bin_s))
        self._min_confirm_bins = int(round(settings.min_confirm_s / layout.bin_s))
        self._bin_s = layout.bin_s
        listened = np.flatnonzero(self.scorer.listened)  # fixed for the execution: the motion plus its tail
        self._first_listened, self._last_listened = int(listened[0]), int(listened[-1])
        self._persist_bins = int(round(settings.persist_s / layout.bin_s))
        self._persist_window_bins = max(1, int(round(settings.persist_window_s / layout.bin_s)))
        self._late_sound_bin: int | None = None  # onset of the first sound rejected as late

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
            if self._candidate.heard is not None:
                self._reject(self._candidate.heard_bin, "the audio ended before it could be told from a burst")
            else:
                self._conclude(self._candidate, int(features.bins[-1]))
        return self.event

    def _decide(self, i: int, evidence: float) -> None:
        scorer = self.scorer
        candidate = self._candidate
        if candidate is not None:
            candidate.evidence.append(evidence)
            if candidate.heard is not None:
                if i >= candidate.persist_until:
                    self._persist(candidate, i)
            elif i >= candidate.confirm_until:
                self._conclude(candidate, i)
            return
        if not scorer.listened[i] or scorer.cusum < scorer.normalisation.threshold or scorer.excursion_start is None:
            return
        start = scorer.excursion_start
        self._candidate = _Candidate(start, i, self._confirmation_end(start, i, self._confirm_bins), 0.0)
        scorer.held = True
        if self._candidate.confirm_until <= i:
            self._conclude(self._candidate, i)

    def _confirmation_end(self, onset: int, alarm: int, bins: int) -> int:
        """The last bin of a confirmation: `bins` after the alarm, sooner where the demand falls (the slide may
        stop there) or the listening ends."""
        ratios = self.states.max_demand_ratio
        last = min(len(ratios) - 1, alarm + bins)
        if self.settings.kinetic_fraction > 0.0 and np.isfinite(ratios[onset]):
            falling = np.flatnonzero(ratios[alarm : last + 1] < self.settings.kinetic_fraction * ratios[onset])
            if len(falling):
                last = alarm + max(int(falling[0]), self._min_confirm_bins)
        return min(last, self._last_listened)

    def _conclude(self, candidate: _Candidate, i: int) -> None:
        settings, scorer, states = self.settings, self.scorer, self.states
        self._candidate = None
        scorer.held = False
        # The second half of the confirmation: a burst that has stopped does not count for its loud start.
        sustain = evidence_rate(candidate.evidence[len(candidate.evidence) // 2 :], settings)
        if candidate.evidence and sustain < 1.0:
            self._reject(
                candidate.onset_bin, f"not sustained: evidence {sustain:.2f} x the drift after the alarm (a burst)"
            )
            return
        onset = slide_onset(scorer.record, self._first_listened, candidate.onset_bin, i, settings, self._bin_s)
        window = states.max_demand_ratio[onset : min(len(states), onset + self._gate_bins + 1)]
        open_bins = np.flatnonzero(window >= settings.gate_ratio)
        if len(open_bins) == 0:
            self._reject(onset, "gate: no object's demand could make it slide there")
            return
        onset += int(open_bins[0])  # a slide starts no earlier than the demand allows
        candidate.impulsiveness = impulsiveness(
            self._recent[onset : i + 1], self._expected_energy[onset : i + 1], scorer.gain
        )
        why = knock_or_burst(scorer.record, candidate.impulsiveness, onset, i, settings)
        if why is not None:
            self._reject(onset, why)
            return
        held = withstood(
            states.demand_ratios,
            states.centroid_speeds,
            self._first_listened,
            onset - self._search_bins,
            onset,
            settings.withstood_margin,
        )
        possible = (states.demand_ratios[onset] >= settings.gate_ratio) & ~held
        if not possible.any():
            self._reject(onset, "withstood: every object held earlier in this motion at a higher demand and speed")
            return
        breakaway, sliding, why = latest_breakaway(
            states, scorer.record.evidence, self._first_listened, onset, possible, self._late_sound_bin, settings
        )
        if sliding is None:
            self._late_sound_bin = breakaway
            self._reject(onset, why)
            return
        onset = breakaway
        heard = heard_slip(
            states,
            scorer.record,
            onset,
            i,
            sliding,
            scorer.cusum / scorer.normalisation.threshold,
            candidate.impulsiveness,
            sustain,
            scorer.tracked_bins >= settings.min_tracked_bins,
            settings,
        )
        persist_until = self._confirmation_end(onset, candidate.alarm_bin, self._persist_bins)
        if persist_until <= i:
            self.event = heard
            return
        candidate.heard, candidate.heard_bin, candidate.persist_until = heard, onset, persist_until
        self._candidate, scorer.held = candidate, True

    def _persist(self, candidate: _Candidate, i: int) -> None:
        """persist_s after the alarm (sooner where the demand falls): a slide the motion drives is still heard,
        a burst has stopped."""
        settings = self.settings
        self._candidate, self.scorer.held = None, False
        heard_for = i - candidate.alarm_bin
        persistence = evidence_rate(candidate.evidence[-min(self._persist_window_bins, heard_for) :], settings)
        if persistence < settings.persist_fraction:
            self._reject(
                candidate.heard_bin,
                f"stopped: evidence {persistence:.2f} x the drift {heard_for * self._bin_s * 1e3:.0f} ms "
                "after the alarm (a burst not tied to the motion)",
            )
            return
        heard = candidate.heard
        self.event = dataclasses.replace(
            heard,
            decided_s=float(self.states.times[i]),
            confidence=float(np.clip(heard.confidence * min(1.0, persistence), 0.0, 1.0)),
            persistence=persistence,
        )

    def _reject(self, onset: int, why: str) -> None:
        self.rejected.append((float(self.states.times[onset]), why))
        self.scorer.reset_excursion()
