"""The plan's clock: when it started and by when it must end (time.perf_counter, s).

The one place the planner reads the clock, so that a test can replace it (a virtual clock in
which time passes only inside the units of work) and check where the deadline is looked at.
"""

from __future__ import annotations

import math
import time


class Deadline:
    """A time limit that started now; `passed()` is checked before every unit of work."""

    def __init__(self, seconds: float = math.inf):
        self.start = time.perf_counter()
        self.end = self.start + seconds

    def limit(self, seconds: float) -> None:
        """End `seconds` after the start."""
        self.end = self.start + seconds

    def passed(self) -> bool:
        return time.perf_counter() > self.end

    def elapsed(self) -> float:
        """s since the start."""
        return time.perf_counter() - self.start
