"""An rclpy ActionClient safe to call from a thread other than the one that spins its node.

rclpy's (Jazzy's) ActionClient registers a request's sequence number after sending it; when the
executor's thread takes the server's answer in between (a goal rejected at once, on a loaded
machine), the answer is dropped ("Ignoring unexpected goal response") and the caller's future
never completes. This client holds one lock while a request is sent and registered and while
the executor takes answers, so an answer is always matched to its request.
"""

from __future__ import annotations

import threading

from rclpy.action import ActionClient


class ThreadSafeActionClient(ActionClient):
    def __init__(self, *args, **kwargs):
        self._requests_lock = threading.RLock()
        super().__init__(*args, **kwargs)

    def take_data(self):
        with self._requests_lock:
            return super().take_data()

    def send_goal_async(self, goal, feedback_callback=None, goal_uuid=None):
        with self._requests_lock:
            return super().send_goal_async(goal, feedback_callback=feedback_callback, goal_uuid=goal_uuid)

    def _cancel_goal_async(self, goal_handle):
        with self._requests_lock:
            return super()._cancel_goal_async(goal_handle)

    def _get_result_async(self, goal_handle):
        with self._requests_lock:
            return super()._get_result_async(goal_handle)
