"""Durable, append-only JSON-lines logs: slip events, and the collection manifest.

Every append is flushed and fsynced before it returns, so a record is on disk even if the
process is killed the next instant. A line torn by a crash mid-write is skipped (and
counted) when the log is read back, and the next append starts a line of its own.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from pathlib import Path


class JsonLinesLog:
    """Appends JSON objects to `path`, one per line, each fsynced before append() returns."""

    def __init__(self, path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        torn_tail = False
        if self.path.exists() and self.path.stat().st_size > 0:
            with open(self.path, "rb") as stream:
                stream.seek(-1, 2)
                torn_tail = stream.read(1) != b"\n"
        self._stream = open(self.path, "a", encoding="utf-8")
        if torn_tail:  # a crash mid-write: start the next record on a line of its own
            self._stream.write("\n")

    def append(self, record: dict) -> None:
        # Python's json writes and reads NaN and Infinity (ground-truth events score inf).
        self._stream.write(json.dumps(record) + "\n")
        self._stream.flush()
        os.fsync(self._stream.fileno())

    def close(self) -> None:
        self._stream.close()

    @staticmethod
    def read(path) -> tuple[list[dict], int]:
        """(records, torn lines skipped) of a log file; an absent file is an empty log."""
        path = Path(path)
        if not path.exists():
            return [], 0
        records, torn = [], 0
        with open(path, encoding="utf-8") as stream:
            for line in stream:
                try:
                    record = json.loads(line)
                except json.JSONDecodeError:
                    torn += 1
                    continue
                if isinstance(record, dict):
                    records.append(record)
                else:
                    torn += 1
        return records, torn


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


def check_slip(event: LoggedSlip) -> None:
    """ValueError naming the field if the event cannot be trained on (NaN, negative speed, ...).

    score may be inf (ground truth); mu_s must be in (0, 2]. The planned acceleration (and so
    alpha) must be > 0: nothing slides on a tray that is not accelerating, so an onset heard
    there (at the very start of a motion, say) is a false alarm, not a friction limit.
    """
    if not (math.isfinite(event.speed) and event.speed >= 0.0):
        raise ValueError(f"speed must be finite and >= 0, got {event.speed}")
    for field in ("acceleration", "alpha"):
        value = getattr(event, field)
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"{field} must be finite and > 0 (no slip without acceleration), got {value}")
    if not 0.0 < event.mu_s <= 2.0:  # False for NaN too
        raise ValueError(f"mu_s must be in (0, 2], got {event.mu_s}")
    if math.isnan(event.score):
        raise ValueError("score is NaN")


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
