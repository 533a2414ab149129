"""The slip event log: what training needs of each heard slip, checked, and kept durably.

`SlipLog` is a JSON-lines log (data.jsonl: every append fsynced, a failed one undone) of
`LoggedSlip` records; `check_slip` refuses a record that training cannot use and
`slip_identity` tells a redelivered event from a new one.

Each event keeps the background its audio was scored against, which is where it came from
(`origin`): "rehearsed" (against an object-free rehearsal of that very trajectory: the collection's
way) is COLLECTION, "motion" (against the calibrated motion model, on any execution: the cell's own
transports) is OPERATION. A line logged before the field existed reads as rehearsed.
"""

from __future__ import annotations

import dataclasses
import math

from tray_transport.data.jsonl import JsonLinesLog

REHEARSED, MOTION = "rehearsed", "motion"  # SlipEvent.background
BACKGROUNDS = (REHEARSED, MOTION)
COLLECTION, OPERATION = "collection", "operation"
ORIGINS = (COLLECTION, OPERATION)


@dataclasses.dataclass(frozen=True)
class LoggedSlip:
    """What training needs of a slip event (SI units, times in ns of ROS time)."""

    stamp_ns: int  # the /joint_states stamp nearest the onset
    onset_ns: int
    object_name: str
    material: str
    mu_s: float  # as configured when the slip was heard
    speed: float  # m/s, tray speed at the onset
    acceleration: float  # m/s^2, tray acceleration norm at the onset
    alpha: float  # as computed by the detector with its mu_s
    score: float
    # m/s^2: the specific force at the tray origin along the tray's normal and across it, from the
    # event's tray acceleration and joint state (physics.tray_motion.specific_force_split); None where
    # the event carried no joint state (then the tray counts as level: s = g, ||t|| = acceleration)
    normal_force: float | None = None
    tangential_force: float | None = None
    background: str = REHEARSED  # what the onset was heard against (BACKGROUNDS)
    confidence: float | None = None  # the detector's, in [0, 1]; None where the event carried none

    @property
    def origin(self) -> str:
        """OPERATION for an event heard against the motion model, COLLECTION for a rehearsed one."""
        return OPERATION if self.background == MOTION else COLLECTION


def demand_ratio(event: LoggedSlip, mu_s: float, gravity: float = 9.81) -> float:
    """alpha of a slip with static coefficient mu_s, as the planner's alpha(v) means it: at s = g, and never
    above the sliding object's own demand ratio.

    The object slid where ||t|| reached mu_s (s - A_z), A_z the vibration's normal amplitude: the
    friction scale it had is 1 - A_z / s, and the vibration's amplitude, what alpha(v) stands for,
    is A_z = s - ||t|| / mu_s. A law of alpha in speed alone takes a tray that neither rises nor sinks
    (s = g, sim.truth_model): alpha = 1 - A_z / g = 1 - (mu_s s - ||t||) / (mu_s g). For a level tray
    (s = g) that is the paper's ||a|| / (mu_s g), which is also what an event without the split gives.

    The planner's cone asks ||t|| <= alpha mu_s s, so the detector's demand ratio of the sliding object
    at its centroid (`event.alpha`, for the event's mu_s; rescaled to this mu_s) is the alpha at which
    the planner would have allowed the very demand that slid. Where the tray sinks (s < g) the reading
    at s = g lies above it (a planner given that alpha allows the demand that slid), and the two are
    read at different points (the tray origin, the object's centroid); the lower one is taken: a slip
    can only make the model more conservative.
    """
    if event.normal_force is not None and event.tangential_force is not None:
        at_g = 1.0 - (mu_s * event.normal_force - event.tangential_force) / (mu_s * gravity)
    else:
        at_g = event.acceleration / (mu_s * gravity)
    if math.isfinite(event.alpha) and event.alpha > 0.0 and event.mu_s > 0.0:
        return min(at_g, event.alpha * event.mu_s / mu_s)
    return at_g


def slip_identity(event: LoggedSlip) -> tuple[int, int, str]:
    """What tells one slip event from another, for de-duplication (SlipEvent has no id field).

    (header stamp, onset time, object name): the detector publishes at most one event per
    execution and per object, its onset time is that execution's start plus the onset heard
    in it (ROS time, ns), and the stamp is the /joint_states sample nearest that onset; two
    different slips share all three only if the same object slid at the same nanosecond twice.
    The measured values (speed, score, ...) are not part of it: a redelivered event carries the
    same ones anyway, and floats make poor keys.
    """
    return event.stamp_ns, event.onset_ns, event.object_name


MAX_NAME_LENGTH = 128  # characters of a logged object name or material


def check_slip(event: LoggedSlip) -> None:
    """ValueError naming the field if the event cannot be trained on (NaN, negative speed, ...).

    score may be inf (ground truth); mu_s must be in (0, 2]. The planned acceleration (and so
    alpha) must be > 0: nothing slides on a tray that is not accelerating, so an onset heard
    there (at the very start of a motion, say) is a false alarm, not a friction limit.
    object_name and material are at most MAX_NAME_LENGTH characters: they are names, and every
    event's are kept in the log, so an unbounded one would grow it without limit.
    background is one of BACKGROUNDS and confidence, where given, in [0, 1].
    """
    for field in ("object_name", "material"):
        length = len(getattr(event, field))
        if length > MAX_NAME_LENGTH:
            raise ValueError(f"{field} is {length} characters long, at most {MAX_NAME_LENGTH} are logged")
    if not (math.isfinite(event.speed) and event.speed >= 0.0):
        raise ValueError(f"speed must be finite and >= 0, got {event.speed}")
    for field in ("acceleration", "alpha"):
        value = getattr(event, field)
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"{field} must be finite and > 0 (no slip without acceleration), got {value}")
    if (event.normal_force is None) != (event.tangential_force is None):
        raise ValueError("normal_force and tangential_force are both given or both None")
    if event.normal_force is not None and not (math.isfinite(event.normal_force) and event.normal_force > 0.0):
        raise ValueError(f"normal_force must be > 0 (the object pressed on the tray), got {event.normal_force}")
    if event.tangential_force is not None and not (
        math.isfinite(event.tangential_force) and event.tangential_force > 0.0
    ):
        raise ValueError(f"tangential_force must be > 0 (no slip without it), got {event.tangential_force}")
    if not 0.0 < event.mu_s <= 2.0:  # False for NaN too
        raise ValueError(f"mu_s must be in (0, 2], got {event.mu_s}")
    if math.isnan(event.score):
        raise ValueError("score is NaN")
    if event.background not in BACKGROUNDS:
        raise ValueError(f"background must be one of {BACKGROUNDS}, got {event.background[:40]!r}")
    if event.confidence is not None and not 0.0 <= event.confidence <= 1.0:  # False for NaN too
        raise ValueError(f"confidence must be in [0, 1], got {event.confidence}")


class SlipLog(JsonLinesLog):
    """The trainer's log of slip events."""

    def append(self, event: LoggedSlip) -> None:
        super().append(dataclasses.asdict(event))

    @staticmethod
    def read(path) -> tuple[list[LoggedSlip], int]:
        """(events, torn or malformed lines skipped) of a slip log."""
        records, torn = JsonLinesLog.read(path)
        events = []
        for record in records:
            try:
                events.append(LoggedSlip(**record))
            except TypeError:
                torn += 1
        return events, torn
