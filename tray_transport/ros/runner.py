"""The one `main()` every node shares: spin until Ctrl-C or shutdown, then clean up.

A node whose streams arrive at hundreds of messages a second (the slip detector: /joint_states at
500 Hz beside the audio) spins on rclpy's EventsExecutor (`events_executor`): the middleware
queues one event per message, where the wait-set executors rebuild their wait set at every
wake-up, which was half of the detector's Python time.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import rclpy
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node

from tray_transport.ros.parameters import BadParameters

BAD_PARAMETERS_EXIT = 2  # the exit status of a node that cannot start with its parameters
EVENTS_WAKE_UP_S = 0.2  # how often an EventsExecutor's loop looks at rclpy.ok() when nothing arrives
# How long an error may precede the context's shutdown and still be part of it: on SIGINT the executor
# can fail on an entity being torn down a moment before rclpy.ok() turns false (seen once, in CI, as
# the EventsExecutor's "Unable to convert call argument '0' to Python object" at a node's stop).
SHUTDOWN_RACE_S = 0.5


def events_executor() -> Executor:
    """rclpy's EventsExecutor (experimental in Jazzy), for `run_node(..., make_executor=events_executor)`."""
    return EventsExecutor()


def _spin(executor: Executor) -> None:
    """Spin until the context shuts down.

    rclpy 7.1's EventsExecutor.spin() runs no timer and does not return on SIGINT (measured here);
    its spin_once with a timeout does both, so it is spun in a loop that also sees the shutdown.
    """
    if isinstance(executor, Executor):
        executor.spin()
        return
    while rclpy.ok():
        executor.spin_once(timeout_sec=EVENTS_WAKE_UP_S)


def run_node(
    make_node: Callable[[], Node], args=None, make_executor: Callable[[], Executor] = SingleThreadedExecutor
) -> None:
    """Initialise rclpy, spin the node on its executor, and shut down cleanly on Ctrl-C.

    A node that cannot start with its parameters (BadParameters) logs "bad parameters: <why>"
    as fatal and the process exits with status 2. An error a callback raises once the context is
    shut down, or within SHUTDOWN_RACE_S before it is, is part of the shutdown (logged, status 0);
    one raised while it stays up ends the process with its traceback.
    """
    rclpy.init(args=args)
    node = None
    bad = None
    try:
        node = make_node()
        executor = make_executor()
        executor.add_node(node)
        _spin(executor)
    except BadParameters as error:
        bad = error
        _logger(make_node).fatal(f"bad parameters: {error}")
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as error:
        if not _shut_down_within(SHUTDOWN_RACE_S):
            raise
        # A callback still running when the shutdown (rclpy's SIGINT thread) invalidated the context
        # fails to publish or create: that is the shutdown, not a fault of the node.
        _logger(make_node).info(f"raised during shutdown, ignored: {type(error).__name__}: {error}")
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    if bad is not None:
        raise SystemExit(BAD_PARAMETERS_EXIT)


def _shut_down_within(seconds: float) -> bool:
    """Whether the default context is, or within `seconds` goes, down."""
    deadline = time.monotonic() + seconds
    while rclpy.ok():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


def _logger(make_node: Callable[[], Node]):
    return rclpy.logging.get_logger(getattr(make_node, "__name__", "node"))
