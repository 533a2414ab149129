"""Listening to simulated executions with the streaming detector, and scoring what it heard.

`listen` feeds an execution's audio to a `StreamingSlipDetector` in chunks (as the node gets
AudioChunks), timing each feed; `score` compares the heard slip with the physics' ground truth:
- a slip is to be heard when some object slid >= 0.5 mm (sim_trial.MIN_DISPLACEMENT_MM); it is
  heard when the event's onset lies from 20 ms before the true first onset to 20 ms after the
  end of the first slip episode; the onset error is event onset - true onset (s);
- an execution without any slip onset that yields an event is a false alarm, as is an event
  more than 20 ms before the true onset; executions whose slips moved less than 0.5 mm are
  neither (a slip too small to count, heard or not);
- alpha error: the event's alpha minus the demand ratio of the same object at the true onset.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from tray_transport.hearing.detector_settings import DetectorSettings, GainEstimate, HeardSlip
from tray_transport.hearing.motion_calibration import LEAD_S, TAIL_S, Calibration
from tray_transport.hearing.motion_state import bin_times, motion_states
from tray_transport.hearing.slip_detector import StreamingSlipDetector
from tray_transport.model.robot import TrayRobot
from tray_transport.model.trajectory import JointTrajectoryData
from tray_transport.sim.slip_trial import PhysicsRun

EARLY_S = 0.02
LATE_S = 0.02


@dataclasses.dataclass
class Heard:
    event: HeardSlip | None
    detector: StreamingSlipDetector
    feed_seconds: list[float]  # CPU time of each chunk's feed, s
    decision_feed_seconds: float | None  # the feed that produced the event, s
    audio_seconds: float


def listen(
    calibration: Calibration,
    robot: TrayRobot,
    executed: JointTrajectoryData,
    objects,
    audio,
    audio_start: float,
    sample_rate: int,
    chunk: int = 1024,
    gain_prior: GainEstimate = GainEstimate(),
    settings: DetectorSettings | None = None,
    states=None,
) -> Heard:
    times = bin_times(executed.duration, LEAD_S, TAIL_S, calibration.layout.bin_s)
    if states is None:
        states = motion_states(robot, executed, times, objects)
    motion_start_index = int(round(-audio_start * sample_rate))
    detector = calibration.detector(states, sample_rate, motion_start_index, gain_prior, settings=settings)
    feeds, decision = [], None
    for begin in range(0, len(audio), chunk):
        clock = time.process_time()
        event = detector.feed(begin, audio[begin : begin + chunk])
        feeds.append(time.process_time() - clock)
        if event is not None:
            decision = feeds[-1]
            break
        if detector.done:
            break
    if detector.event is None:
        clock = time.process_time()
        if detector.finish() is not None:
            decision = time.process_time() - clock
        feeds.append(time.process_time() - clock)
    return Heard(detector.event, detector, feeds, decision, len(audio) / sample_rate)


@dataclasses.dataclass
class Outcome:
    kind: str  # 'hit', 'miss', 'false_alarm', 'quiet' (no slip, nothing heard), 'small' (slip < 0.5 mm)
    onset_error_s: float | None = None
    alpha_error: float | None = None
    confidence: float | None = None
    decision_delay_s: float | None = None  # decided_s - true onset


def score(heard: Heard, physics: PhysicsRun, states_with_objects=None) -> Outcome:
    event = heard.event
    onset = physics.first_onset()
    if onset is None:
        return Outcome("false_alarm", confidence=event.confidence) if event else Outcome("quiet")
    if not physics.slid:
        return Outcome("small", confidence=event.confidence if event else None)
    if event is None:
        return Outcome("miss")
    episode_end = physics.episodes()[0][1]
    if event.onset_s < onset - EARLY_S:
        return Outcome("false_alarm", event.onset_s - onset, confidence=event.confidence)
    if event.onset_s > episode_end + LATE_S:
        return Outcome("miss", event.onset_s - onset, confidence=event.confidence)
    alpha_error = None
    states = heard.detector.states
    if states.demand_ratios is not None and states.demand_ratios.shape[1]:
        truth_bin = int(np.argmin(np.abs(states.times - onset)))
        worst = states.object_names.index(event.object_name)
        alpha_error = event.alpha - float(states.demand_ratios[truth_bin, worst])
    return Outcome("hit", event.onset_s - onset, alpha_error, event.confidence, event.decided_s - onset)


def summarise(outcomes: list[Outcome]) -> dict:
    hits = [o for o in outcomes if o.kind == "hit"]
    to_hear = [o for o in outcomes if o.kind in ("hit", "miss")]
    no_slip = [o for o in outcomes if o.kind in ("quiet", "false_alarm") and o.onset_error_s is None]
    errors = np.array([abs(o.onset_error_s) for o in hits]) * 1e3
    signed = np.array([o.onset_error_s for o in hits]) * 1e3
    alpha = np.array([o.alpha_error for o in hits if o.alpha_error is not None and np.isfinite(o.alpha_error)])
    delays = np.array([o.decision_delay_s for o in hits]) * 1e3

    def q(x, p):
        return round(float(np.percentile(x, p)), 2) if len(x) else None

    return {
        "slips_to_hear": len(to_hear),
        "heard": len(hits),
        "recall": round(len(hits) / len(to_hear), 3) if to_hear else None,
        "onset_error_median_ms": q(errors, 50),
        "onset_error_p95_ms": q(errors, 95),
        "onset_signed_median_ms": q(signed, 50),
        "alpha_error_median": round(float(np.median(alpha)), 4) if len(alpha) else None,
        "alpha_abs_error_p95": round(float(np.percentile(np.abs(alpha), 95)), 4) if len(alpha) else None,
        "decision_delay_median_ms": q(delays, 50),
        "decision_delay_p95_ms": q(delays, 95),
        "executions_without_slip": len(no_slip),
        "false_alarms": sum(o.kind == "false_alarm" for o in outcomes),
        "false_alarms_without_slip": sum(o.kind == "false_alarm" for o in no_slip),
        "false_alarms_before_slip": sum(o.kind == "false_alarm" and o.onset_error_s is not None for o in outcomes),
        "small_slips": sum(o.kind == "small" for o in outcomes),
    }
