"""An executor spun on a thread of its own, stopped so that what it waits on can be destroyed after.

rclpy 7.1's `Executor.shutdown()` does not wait: it returns at once and frees the executor's guard
conditions, while the spinning thread may be about to build its next wait set. That wait set then
holds no guard condition, nothing wakes it, and destroying a node it waits on (or the process's
exit) crashed the mock driver with SIGSEGV on Ctrl-C, about once in a hundred stops. A SpinThread
spins with a bounded `spin_once` timeout instead and is told to stop by a flag: `stop()` returns
once the thread has left the executor for good, and only then shuts the executor down.

A multi-threaded executor's callbacks run on its thread pool, which neither leaves with the spinning
thread nor is joined by rclpy 7.1.6's shutdown (upstream rclpy#1309, in Jazzy from #1670, joins it):
`stop()` joins it, so that a handler already queued never runs on a node being destroyed.
"""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor

from rclpy.executors import Executor, ExternalShutdownException, ShutdownException

WAKE_UP_S = 0.05  # the longest a stop waits for the thread to see its flag (s)


class SpinThread:
    """Spin `executor` on a daemon thread named `name` until `stop()` or the context's shutdown."""

    def __init__(self, executor: Executor, name: str):
        self.executor = executor
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._spin, name=name, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        context = self.executor.context
        try:
            while not self._stopping.is_set() and context.ok():
                self.executor.spin_once(timeout_sec=WAKE_UP_S)
        except (ExternalShutdownException, ShutdownException):  # Ctrl-C: the node's destroy_node follows
            pass

    def stop(self, timeout: float = 10.0) -> bool:
        """Stop spinning, shut the executor down and wait for its pool's callbacks; False (executor left
        up) if the thread is still inside a callback after `timeout` s, so that its entities are not
        destroyed under it."""
        self._stopping.set()
        self._thread.join(timeout)
        if self._thread.is_alive():
            return False
        # The pool first: a callback that returns wakes the executor through its guard condition, which
        # the executor's shutdown frees.
        pool = getattr(self.executor, "_executor", None)  # a MultiThreadedExecutor's
        if isinstance(pool, ThreadPoolExecutor):
            pool.shutdown(wait=True)  # its running and queued callbacks return (a goal's loop sees the shutdown)
        self.executor.shutdown()
        return True
