"""The slip detector's settings, what it carries between executions and what it reports.

`DetectorSettings` is the one list of the detector's parameters (each field: default, description with
its unit, range; the node declares its parameters from it); `GainEstimate` the microphone's gain
against calibration carried from one execution to the next; `Normalisation` the evidence's
normalisation and CUSUM threshold from calibration; `HeardSlip` the event; `BinRecord` what the
scorer computed per 2 ms bin. See `slip_detector` for the method.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np


def _setting(default, description: str, low=None, high=None):
    """A DetectorSettings field: default, description with its unit, closed range (None: unbounded)."""
    return dataclasses.field(default=default, metadata={"description": description, "range": (low, high)})


@dataclasses.dataclass(frozen=True)
class DetectorSettings:
    """The detector's parameters (the one list a node declares its parameters from)."""

    gate_ratio: float = _setting(
        0.3, "Demand ratio ||t||/(mu_s a.n) some object needs for an onset to be heard", 0.0, 2.0
    )
    gate_window_s: float = _setting(0.01, "s after a candidate onset within which the gate may open", 0.0, 0.1)
    withstood_margin: float = _setting(
        0.05,
        "An object is not heard starting to slide where earlier in the motion it held at a demand ratio this "
        "fraction higher and a speed as high (alpha does not grow with speed); a large value turns it off",
        0.0,
        100.0,
    )
    late_tolerance_s: float = _setting(
        0.01,
        "s an onset may lie after a bin where an object's demand ratio reached 1 (it slid there at the latest, "
        "alpha <= 1) and still be moved back to it without asking for evidence in between",
        0.0,
        0.5,
    )
    late_evidence: float = _setting(
        0.25,
        "Mean capped evidence, in units of the CUSUM drift, asked between that bin and a later onset for the "
        "slide to have sounded since (its onset is moved back there); less: it is not that object's breakaway",
        0.0,
        10.0,
    )
    cusum_drift: float = _setting(1.0, "CUSUM drift k, in units of the normalised evidence", 0.0, 10.0)
    evidence_cap: float = _setting(3.0, "Most evidence one 2 ms bin adds to the CUSUM", 0.1, 100.0)
    threshold_margin: float = _setting(
        0.2, "The threshold is the calibration's largest CUSUM times (1 + this)", 0.0, 10.0
    )
    onset_offset_s: float = _setting(0.0, "s added to the onset found", -0.05, 0.05)
    onset_search_s: float = _setting(0.03, "s before the CUSUM's excursion the change point is looked for", 0.0, 0.2)
    onset_method: str = _setting(
        "ramp",
        "'ramp' (the excess power's rise extrapolated to zero), 'split' (the change point of the evidence's mean)",
    )
    ramp_window_s: float = _setting(0.04, "s after the change point the ramp is fitted over", 0.004, 0.5)
    ramp_back_s: float = _setting(0.02, "s before the change point the ramp may start", 0.0, 0.2)
    transient_evidence: float = _setting(
        6.0, "Evidence of one bin that marks a breakaway transient (0: none)", 0.0, 1000.0
    )
    transient_offset_s: float = _setting(
        -0.003, "s added to a transient's bin (it is heard once it fills the frame's end)", -0.05, 0.05
    )
    confirm_s: float = _setting(0.03, "s of sustained evidence asked after the alarm", 0.0, 0.5)
    min_confirm_s: float = _setting(0.008, "s of confirmation asked even where the demand falls", 0.0, 0.5)
    persist_s: float = _setting(
        0.16,
        "s after the alarm at which a confirmed slide must still be heard: longer than a burst not tied to the "
        "motion, shorter than a slide the motion drives (0: not asked; the event waits for it)",
        0.0,
        1.0,
    )
    persist_window_s: float = _setting(
        0.04, "s of evidence, ending persist_s after the alarm, it is judged on", 0.002, 0.5
    )
    persist_fraction: float = _setting(
        0.5, "Mean capped evidence over that window, in units of the CUSUM drift, a slide keeps", 0.0, 10.0
    )
    kinetic_fraction: float = _setting(
        0.6,
        "The confirmation and the persistence end sooner where the demand falls below this times its onset value, "
        "where a slide may stop: a lower bound on the objects' mu_k / mu_s (0: never; they wait their full time)",
        0.0,
        1.0,
    )
    combination: str = _setting(
        "matched",
        "How the bands' z-scores make the evidence: 'mean', or 'matched' (the largest of "
        "white, pink and blue slip spectra matched against the predicted background)",
    )
    max_impulsiveness: float = _setting(0.4, "Largest share of an excess's energy one 2 ms bin may hold", 0.0, 1.0)
    max_reference_z: float = _setting(
        2.0,
        "Median z-score of the reference band (below the sliding band) from onset to decision above which an excess "
        "is broadband, not friction noise (a burst)",
        0.0,
        1e3,
    )
    reference_fraction: float = _setting(
        0.0, "... when also above this fraction of the sliding band's median evidence there", 0.0, 10.0
    )
    max_decay_db: float = _setting(
        6.0,
        "Most the excess may fall from the first to the last third of onset to "
        "decision, dB (a knock's ringing decays, a slide's noise does not)",
        0.0,
        100.0,
    )
    tracking_quiet_s: float = _setting(
        0.05, "Level tracking time constant where no object can slide (0: not tracked there), s", 0.0, 10.0
    )
    tracking_open_s: float = _setting(
        0.2, "Level tracking time constant where one can (0: not tracked there), s", 0.0, 10.0
    )
    tracking_clip: float = _setting(3.0, "Level tracking: residuals clipped to this many spreads", 0.5, 100.0)
    freeze_fraction: float = _setting(
        1.0, "Level tracking holds while the CUSUM is above this fraction of the threshold", 0.0, 1.0
    )
    gain_prior_bins: float = _setting(
        100.0, "Weight of the session's gain estimate, in bins of this execution", 0.0, 1e6
    )
    min_tracked_bins: int = _setting(5, "Bins of level tracking below which confidence is halved", 0, 10000)
    listen_tail_s: float = _setting(0.05, "s after the motion's end still listened to", 0.0, 1.0)

    def __post_init__(self):
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            low, high = field.metadata["range"]
            if field.name == "onset_method":
                if value not in ("ramp", "split"):
                    raise ValueError(f"detector setting onset_method = {value!r}: use 'ramp' or 'split'")
                continue
            if field.name == "combination":
                if value not in ("mean", "matched"):
                    raise ValueError(f"detector setting combination = {value!r}: use 'mean' or 'matched'")
                continue
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"detector setting {field.name} = {value!r} is not a finite number")
            if (low is not None and value < low) or (high is not None and value > high):
                raise ValueError(f"detector setting {field.name} = {value} is outside [{low}, {high}]")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, raw: dict) -> DetectorSettings:
        known = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in raw.items() if k in known})


@dataclasses.dataclass(frozen=True)
class GainEstimate:
    """The microphone's gain against calibration, dB, and how many bins of tracking it rests on."""

    gain_db: float = 0.0
    bins: float = 0.0

    def merged(self, other: GainEstimate, keep: float = 0.9) -> GainEstimate:
        """The session's estimate after an execution's (`other`), older evidence discounted by `keep`."""
        weight = keep * self.bins + other.bins
        if weight <= 0.0:
            return self
        return GainEstimate((keep * self.bins * self.gain_db + other.bins * other.gain_db) / weight, weight)


@dataclasses.dataclass(frozen=True)
class Normalisation:
    """The evidence's normalisation and the CUSUM threshold, from calibration."""

    mean: float  # m0, of mean_b z_b over object-free motions the model had not seen
    spread: float  # s0
    threshold: float  # h, CUSUM units


@dataclasses.dataclass(frozen=True)
class HeardSlip:
    """A slide heard in an execution."""

    onset_s: float  # s from the motion start
    decided_s: float  # s from the motion start: the audio time at which it was decided
    object_name: str  # the object with the highest demand ratio at the onset
    alpha: float  # its demand ratio ||t|| / (mu_s s) at the onset (the paper's |a| / (mu_s g) on a level line)
    speed: float  # m/s, its centroid's speed at the onset
    demand_ratios: dict[str, float]  # every object's ratio at the onset (+inf: lifted)
    confidence: float  # in [0, 1]
    score: float  # the CUSUM at the confirmation over the threshold
    impulsiveness: float  # the largest 2 ms share of the excess energy, onset to alarm
    sustain: float  # mean evidence during confirmation over the CUSUM drift
    gain_db: float  # the tracked gain at the onset
    gain_tracked: bool  # whether the gain rested on enough bins
    persistence: float = math.inf  # mean capped evidence persist_s after the alarm over the drift (inf: not asked)


@dataclasses.dataclass
class BinRecord:
    """What the detector computed for each bin, for plots and calibration."""

    evidence: np.ndarray  # (T,) normalised evidence e(i) (NaN: not heard yet)
    cusum: np.ndarray  # (T,) C(i)
    gain_db: np.ndarray  # (T,) g(i)
    excess_db: np.ndarray  # (T,) precision-weighted mean of L_b - c_b - g(i), dB
    reference_z: np.ndarray  # (T,) z-score of the reference band (below the sliding band)
