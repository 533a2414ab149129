"""What tells a confirmed excursion of the slip detector from a knock or a burst, and the event it makes.

Pure functions of the detector's bin record (`detector_settings.BinRecord`) and the motion's states;
`slip_detector.StreamingSlipDetector` calls them in the order of its module docstring. Bins are
the detector's 2 ms bins; `onset` and `end` index them.
"""

from __future__ import annotations

import math

import numpy as np

from tray_transport.hearing.detector_settings import BinRecord, DetectorSettings, HeardSlip
from tray_transport.hearing.motion_state import MotionStates
from tray_transport.hearing.onset_location import band_contrast, excess_decay, full_demand_bins


def evidence_rate(evidence, settings: DetectorSettings) -> float:
    """Mean of the evidence, each bin capped at evidence_cap (a loud start does not count for a stop), in units
    of the CUSUM drift; inf without a drift or without evidence."""
    capped = np.minimum(np.asarray(evidence, dtype=float), settings.evidence_cap)
    if settings.cusum_drift <= 0 or len(capped) == 0:
        return math.inf
    return float(np.mean(capped)) / settings.cusum_drift


def impulsiveness(recent_energy: np.ndarray, expected_energy: np.ndarray, gain_db: float) -> float:
    """The largest 2 ms share of the sliding band's excess energy over the bins given (a knock's sits in one
    or two)."""
    excess = np.maximum(0.0, recent_energy - 10.0 ** (gain_db / 10.0) * expected_energy)
    total = float(excess.sum())
    return float(excess.max() / total) if total > 0.0 else 0.0


def knock_or_burst(record: BinRecord, impulsive: float, onset: int, end: int, settings: DetectorSettings) -> str | None:
    """Why the excursion from `onset` to `end` is a knock or a broadband burst, or None where it may be a slide."""
    if impulsive > settings.max_impulsiveness:
        return f"impulsive: {impulsive:.2f} of its energy in one 2 ms bin (a knock)"
    decay = excess_decay(record.excess_db, onset, end)
    if decay > settings.max_decay_db:
        return f"decaying: its excess fell {decay:.1f} dB from onset to decision (a knock ringing)"
    reference, sliding = band_contrast(record, onset, end)
    if reference > settings.max_reference_z and reference > settings.reference_fraction * sliding:
        return (
            f"broadband: {reference:.1f} spreads above the background below the sliding band "
            f"too ({sliding:.1f} in it), not friction noise (a burst)"
        )
    return None


def latest_breakaway(
    states: MotionStates,
    evidence: np.ndarray,
    first: int,
    onset: int,
    possible: np.ndarray,
    late_sound_bin: int | None,
    settings: DetectorSettings,
) -> tuple[int, int | None, str | None]:
    """(onset, sliding object (a column), None) once alpha <= 1 is applied, or (bin, None, why) rejected.

    An object whose demand ratio reached 1 before `onset` slid there at the latest (`full_demand_bins`,
    from bin `first`). The object is the `possible` one with the highest ratio at the onset among those
    that had not reached it more than late_tolerance_s before; where it reached it within that, the onset moves
    back there. Where every possible object reached it earlier, the sound is their slide heard late only
    if the evidence from the earliest such bin to the onset (to `late_sound_bin`, the first sound rejected
    so, whose own later excursions are no news) averages late_evidence x the drift (a slide at -10 dB
    sounds before the CUSUM confirms it; a burst later in the motion does not): the onset moves back
    there. A rejection returns the bin the sound was judged up to."""
    full = full_demand_bins(states.demand_ratios, first, onset)
    reached = full >= 0
    lateness = states.times[onset] - states.times[np.where(reached, full, onset)]
    late = possible & reached & (lateness > settings.late_tolerance_s + 1e-9)
    on_time = possible & ~late
    if on_time.any():
        sliding = int(np.argmax(np.where(on_time, states.demand_ratios[onset], -np.inf)))
        return (int(full[sliding]) if full[sliding] >= 0 else onset), sliding, None
    earliest = int(full[late].min())
    until = onset if late_sound_bin is None else min(onset, late_sound_bin)
    sounded = evidence_rate(evidence[earliest:until], settings)
    if sounded < settings.late_evidence:
        return (
            until,
            None,
            (
                f"late: the demand reached mu_s at {states.times[earliest]:.3f} s (alpha <= 1: it slid there at the "
                f"latest) and nothing sounded since (evidence {sounded:.2f} x the drift): not its breakaway"
            ),
        )
    first_there = late & (full == earliest)
    return earliest, int(np.argmax(np.where(first_there, states.demand_ratios[earliest], -np.inf))), None


def heard_slip(
    states: MotionStates,
    record: BinRecord,
    onset: int,
    decided: int,
    sliding: int,
    score: float,
    impulsive: float,
    sustain: float,
    tracked: bool,
    settings: DetectorSettings,
) -> HeardSlip:
    """The event of object `sliding` (a column of the states) from `onset`, decided at bin `decided`; its
    confidence as slip_detector's module docstring gives it (before the persistence's factor)."""
    ratios = states.demand_ratios[onset]
    ratio = ratios[sliding]
    gate = float(np.clip((ratio - settings.gate_ratio) / 0.2, 0.0, 1.0)) if np.isfinite(ratio) else 1.0
    confidence = (1.0 - math.exp(-score)) * math.sqrt(gate) * (1.0 - impulsive)
    confidence *= min(1.0, sustain / 2.0) if math.isfinite(sustain) else 1.0
    if not tracked:
        confidence *= 0.5
    return HeardSlip(
        onset_s=float(states.times[onset]),
        decided_s=float(states.times[decided]),
        object_name=states.object_names[sliding],
        alpha=float(ratio),
        speed=float(states.centroid_speeds[onset, sliding]),
        demand_ratios={name: float(r) for name, r in zip(states.object_names, ratios)},
        confidence=float(np.clip(confidence, 0.0, 1.0)),
        score=float(score),
        impulsiveness=impulsive,
        sustain=sustain if math.isfinite(sustain) else 0.0,
        gain_db=float(record.gain_db[onset]),
        gain_tracked=tracked,
    )
