"""A durable, append-only log of slip events: one JSON object per line.

Every append is flushed and fsynced before it returns, so an event the trainer has taken is
on disk even if the process is killed the next instant. A line torn by a crash mid-write is
skipped (and counted) when the log is read back.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path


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


class SlipLog:
    def __init__(self, path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        torn_tail = False
        if self.path.exists() and self.path.stat().st_size > 0:
            with open(self.path, "rb") as stream:
                stream.seek(-1, 2)
                torn_tail = stream.read(1) != b"\n"
        self._stream = open(self.path, "a", encoding="utf-8")
        if torn_tail:  # a crash mid-write: start the next event on a line of its own
            self._stream.write("\n")

    def append(self, event: LoggedSlip) -> None:
        # Python's json writes and reads NaN and Infinity (ground-truth events score inf).
        self._stream.write(json.dumps(dataclasses.asdict(event)) + "\n")
        self._stream.flush()
        os.fsync(self._stream.fileno())

    def close(self) -> None:
        self._stream.close()

    @staticmethod
    def read(path) -> tuple[list[LoggedSlip], int]:
        """(events, torn lines skipped) of a log file; an absent file is an empty log."""
        path = Path(path)
        if not path.exists():
            return [], 0
        events, torn = [], 0
        with open(path, encoding="utf-8") as stream:
            for line in stream:
                try:
                    events.append(LoggedSlip(**json.loads(line)))
                except (json.JSONDecodeError, TypeError, KeyError, ValueError):
                    torn += 1
        return events, torn
