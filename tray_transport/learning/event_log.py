"""Durable, append-only JSON-lines logs: slip events, and the collection manifest.

Every append is written and fsynced before it returns, so a record is on disk even if the
process is killed the next instant. An append that fails (a full or read-only disk: OSError)
is undone before the error is raised: the file is truncated back to its size before the write,
so no torn line is left behind and the records before it read back as they were. A line torn
anyway (a crash mid-write, or an undo that failed) is skipped (and counted) when the log is read
back, and the next append starts a line of its own.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from pathlib import Path


class JsonLinesLog:
    """Appends JSON objects to `path`, one per line, each fsynced before append() returns.

    The file is opened for each append and closed after it, so nothing is held open between
    appends (a file system can be remounted, a failed disk does not leave a broken handle) and
    each append sees the file as it is on disk. The file and its folder are made by the first
    append.
    """

    def __init__(self, path):
        self.path = Path(path)

    def append(self, record: dict) -> None:
        """Write `record` as one line and fsync it; on OSError nothing of it stays in the file."""
        # Python's json writes and reads NaN and Infinity (ground-truth events score inf).
        line = (json.dumps(record) + "\n").encode("utf-8")
        flags = os.O_RDWR | os.O_APPEND | os.O_CREAT | os.O_CLOEXEC
        try:
            descriptor = os.open(self.path, flags, 0o644)
        except FileNotFoundError:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            descriptor = os.open(self.path, flags, 0o644)
        try:
            size = os.fstat(descriptor).st_size
            if size and os.pread(descriptor, 1, size - 1) != b"\n":  # a torn tail: start a line of our own
                line = b"\n" + line
            try:
                _write_all(descriptor, line)
                os.fsync(descriptor)
            except OSError as error:
                try:  # undo the part that was written: the log ends where it ended before
                    os.ftruncate(descriptor, size)
                    os.fsync(descriptor)
                except OSError as undo_error:
                    error.add_note(f"{self.path} may end in a torn line (skipped when read): {undo_error}")
                raise
        finally:
            os.close(descriptor)

    def close(self) -> None:
        """Nothing is held open between appends; kept so a log can be used like a file."""

    @staticmethod
    def read(path) -> tuple[list[dict], int]:
        """(records, torn lines skipped) of a log file; an absent file is an empty log."""
        path = Path(path)
        if not path.exists():
            return [], 0
        records, torn = [], 0
        # The log is ASCII (json escapes the rest); a damaged byte makes its line torn, not the read fail.
        with open(path, encoding="utf-8", errors="replace") as stream:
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


def _write_all(descriptor: int, data: bytes) -> None:
    """os.write until all of `data` is written (a full disk makes a write short, then raise)."""
    view = memoryview(data)
    while view:
        written = os.write(descriptor, view)
        if written == 0:
            raise OSError(f"wrote 0 of {len(view)} bytes")
        view = view[written:]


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


MAX_NAME_LENGTH = 128  # characters of a logged object name or material


def check_slip(event: LoggedSlip) -> None:
    """ValueError naming the field if the event cannot be trained on (NaN, negative speed, ...).

    score may be inf (ground truth); mu_s must be in (0, 2]. The planned acceleration (and so
    alpha) must be > 0: nothing slides on a tray that is not accelerating, so an onset heard
    there (at the very start of a motion, say) is a false alarm, not a friction limit.
    object_name and material are at most MAX_NAME_LENGTH characters: they are names, and every
    event's are kept in the log, so an unbounded one would grow it without limit.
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
