"""Polling a condition with a deadline, for tests that wait on another process or thread."""

from __future__ import annotations

import time
from collections.abc import Callable


def eventually(condition: Callable[[], object], timeout: float, period: float = 0.05) -> bool:
    """True as soon as `condition()` is truthy, False once `timeout` s have passed without it."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(period)
    return True


def wait_until(condition: Callable[[], object], within: float, what: str) -> None:
    """Polls `condition` until it holds; fails the test with `what` after `within` s."""
    assert eventually(condition, within), what
