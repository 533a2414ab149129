"""Listening to one execution: against its rehearsal's reference, or against the motion model.

The slip detector node gives each execution it accepts one listener when the execution's audio
begins:

- "rehearsed" (REHEARSED): the trajectory has a per-trajectory reference (an object-free
  rehearsal of this very trajectory, hearing.calibration.ReferenceStore). Its bins are scored by
  hearing.onset.StreamingOnset; the first onset before the planned peak speed is the event,
  attributed to the configured object. Its confidence is 1 - exp(-score / threshold): monotone in
  the score (the band z-score at the onset), 0.63 at the reference's threshold, towards 1 above.
  Its alpha (the node's |a| / (mu_s g) of the tray's acceleration) is the object's demand ratio.
- "motion" (MOTION): a motion calibration is loaded (hearing.motion_calibration.Calibration):
  a StreamingSlipDetector over the executed motion's states on its 2 ms bins with the demand
  ratios of the objects on the tray; the event is the detector's HeardSlip. The microphone's
  gain estimate is carried from one execution to the next (`MotionHearing.gain`,
  detector_settings.GainEstimate.merged) once each execution's audio is over.
- neither: the execution is not listened to.

Sample indices are those of the audio stream fed; times are s from the motion start.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from tray_transport.hearing.calibration import TrajectoryReference
from tray_transport.hearing.detector_settings import GainEstimate, HeardSlip
from tray_transport.hearing.motion_calibration import LEAD_S, TAIL_S, Calibration
from tray_transport.hearing.motion_state import MotionStates, bin_times, motion_states
from tray_transport.hearing.onset import StreamingOnset
from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import TrayRobot
from tray_transport.model.trajectory import JointTrajectoryData

REHEARSED = "rehearsed"
MOTION = "motion"
# s of audio around the motion a motion listener needs: the calibration's lead and tail, plus a
# frame (10 ms) and a chunk's worth (1024 frames at 44.1 kHz: 23 ms) for where the chunks fall.
MOTION_LEAD_S = LEAD_S + 0.04
MOTION_TAIL_S = TAIL_S + 0.04


@dataclasses.dataclass(frozen=True)
class HeardOnset:
    """The first slide heard in one execution, as the node publishes it."""

    onset_s: float  # s from the motion start
    score: float  # rehearsed: band z-score at the onset; motion: CUSUM at the decision over the threshold
    confidence: float  # in (0, 1]: a ranking of how clear the evidence was, not a probability
    background: str  # REHEARSED or MOTION
    sliding: TransportedObject  # the object the slide is attributed to
    demand_ratios: dict[str, float] | None = None  # motion: every object's ratio (+inf: lifted)
    alpha: float | None = None  # motion: the sliding object's demand ratio; rehearsed: None (the node's)
    heard: HeardSlip | None = None  # motion: the detector's event


class RehearsedListener:
    """An execution of a rehearsed trajectory, scored against its reference (hearing.onset.StreamingOnset)."""

    background = REHEARSED

    def __init__(self, reference: TrajectoryReference, motion_start_index: int, configured: TransportedObject):
        self.stream = StreamingOnset(reference.detector, motion_start_index, reference.until)
        self.threshold = float(reference.detector.threshold)
        self.configured = configured

    def feed(self, first_sample_index: int, samples: np.ndarray) -> HeardOnset | None:
        """A chunk of the execution's audio; the onset the first time it is heard, else None."""
        if self.stream.onset is not None or self.stream.feed(first_sample_index, samples) is None:
            return None
        score = max(self.stream.scores)
        return HeardOnset(
            self.stream.onset, score, rehearsed_confidence(score, self.threshold), REHEARSED, self.configured
        )

    def finish(self) -> HeardOnset | None:
        """The audio is over: a rehearsed onset is heard while it streams, never afterwards."""
        return None


def rehearsed_confidence(score: float, threshold: float) -> float:
    """1 - exp(-score / threshold), in (0, 1] for a score above a positive threshold (1 where the threshold is not)."""
    if not threshold > 0.0:
        return 1.0
    return float(np.clip(1.0 - math.exp(-max(score, 0.0) / threshold), 1e-6, 1.0))


class MotionHearing:
    """The motion calibration and what is carried from one execution to the next (the microphone's gain)."""

    def __init__(self, calibration: Calibration, robot: TrayRobot):
        self.calibration = calibration
        self.robot = robot
        self.gain = GainEstimate()
        self.executions_heard = 0  # executions whose gain evidence was merged

    def states(self, executed: JointTrajectoryData, objects: Sequence[TransportedObject]) -> MotionStates:
        """The executed motion (t = 0 at its start) on the calibration's bins, with the objects' demand ratios."""
        times = bin_times(executed.duration, LEAD_S, TAIL_S, self.calibration.layout.bin_s)
        return motion_states(self.robot, executed, times, objects)

    def listener(
        self,
        states: MotionStates,
        objects: Sequence[TransportedObject],
        sample_rate: int,
        motion_start_index: int,
    ) -> MotionListener:
        """A listener for one execution, starting from the session's gain estimate."""
        detector = self.calibration.detector(states, sample_rate, motion_start_index, gain_prior=self.gain)
        return MotionListener(detector, objects, self)

    def merge_gain(self, estimate: GainEstimate) -> None:
        """An execution's own gain evidence, into the session's estimate."""
        self.gain = self.gain.merged(estimate)
        self.executions_heard += 1


class MotionListener:
    """An execution heard against the motion model (hearing.slip_detector.StreamingSlipDetector)."""

    background = MOTION

    def __init__(self, detector, objects: Sequence[TransportedObject], hearing: MotionHearing):
        self.detector = detector
        self.objects = {o.name: o for o in objects}
        self.hearing = hearing
        self._reported = False
        self._finished = False

    def feed(self, first_sample_index: int, samples: np.ndarray) -> HeardOnset | None:
        """A chunk of the execution's audio; the event the first time it is decided, else None."""
        if self.detector.done:
            return None
        return self._report(self.detector.feed(first_sample_index, samples))

    def finish(self) -> HeardOnset | None:
        """The audio is over: what is left is scored as if silence followed; the gain goes to the session."""
        if self._finished:
            return None
        self._finished = True
        event = self.detector.finish()
        self.hearing.merge_gain(self.detector.scorer.gain_estimate())
        return self._report(event)

    def _report(self, event: HeardSlip | None) -> HeardOnset | None:
        if event is None or self._reported:
            return None
        self._reported = True
        return HeardOnset(
            event.onset_s,
            event.score,
            event.confidence,
            MOTION,
            self.objects[event.object_name],
            dict(event.demand_ratios),
            event.alpha,
            event,
        )
