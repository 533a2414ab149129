"""`run_node`'s shutdown: a callback still running when the context is shut down from another thread
(rclpy's signal thread does so on SIGINT, while the executor's thread may be inside a callback) fails
to publish; that error is the shutdown itself, and the node exits with status 0, saying so. An error
raised while the context is up is not hidden: the process exits non-zero with its traceback; one a
moment before the context goes down (an executor failing on an entity SIGINT is tearing down) is
part of the shutdown. Both for
rclpy's default executor and for the EventsExecutor (`events_executor`), whose own spin() runs no timer."""

import sys
import textwrap
import time

import pytest

from helpers.ros import NodeProcess

NODE = textwrap.dedent(
    """
    import sys, threading, time
    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import String
    from tray_transport.ros.runner import events_executor, run_node

    class PublishesDuringShutdown(Node):
        def __init__(self):
            super().__init__("publishes_during_shutdown")
            self.publisher = self.create_publisher(String, "chatter", 10)
            self.create_timer(0.05, self.tick)

        def tick(self):
            if sys.argv[1] == "fail":
                raise ValueError("a real error, context up")
            if sys.argv[1] == "race":  # the executor fails a moment before the SIGINT's shutdown shows
                threading.Timer(0.1, rclpy.try_shutdown).start()
                raise RuntimeError("Unable to convert call argument '0' to Python object")
            print("in callback", flush=True)
            threading.Timer(0.1, rclpy.try_shutdown).start()  # what rclpy's signal thread does on SIGINT
            while rclpy.ok():  # a slow callback, still running when the context goes down
                time.sleep(0.01)
            self.publisher.publish(String(data="late"))  # RCLError: the publisher's context is invalid

    if sys.argv[2] == "events":
        run_node(PublishesDuringShutdown, make_executor=events_executor)
    else:
        run_node(PublishesDuringShutdown)
    """
)


EXECUTORS = pytest.mark.parametrize("executor", ["default", "events"])


def run_to_exit(tmp_path, mode: str, executor: str) -> NodeProcess:
    """The node above in `mode` ("shutdown" or "fail"), once it has exited by itself (within 60 s)."""
    script = tmp_path / "node.py"
    script.write_text(NODE)
    node = NodeProcess([sys.executable, str(script), mode, executor])
    deadline = time.monotonic() + 60
    while node.alive and time.monotonic() < deadline:
        time.sleep(0.05)
    return node


@EXECUTORS
def test_a_callback_caught_by_the_shutdown_does_not_make_the_exit_unclean(tmp_path, executor):
    node = run_to_exit(tmp_path, "shutdown", executor)
    assert node.stop() == 0
    node.wait_for_line("raised during shutdown.*RCLError", timeout=5)


@EXECUTORS
def test_an_error_just_before_the_shutdown_is_part_of_it(tmp_path, executor):
    node = run_to_exit(tmp_path, "race", executor)
    assert node.stop() == 0
    node.wait_for_line("raised during shutdown.*Unable to convert", timeout=5)


@EXECUTORS
def test_an_error_while_the_context_is_up_still_fails_the_process(tmp_path, executor):
    node = run_to_exit(tmp_path, "fail", executor)
    assert node.stop() == 1
    node.wait_for_line("ValueError: a real error, context up", timeout=5)
