"""The one `main()` every node shares: spin until Ctrl-C or shutdown, then clean up."""

from __future__ import annotations

from collections.abc import Callable

import rclpy
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from tray_transport.ros.parameters import BadParameters

BAD_PARAMETERS_EXIT = 2  # the exit status of a node that cannot start with its parameters


def run_node(
    make_node: Callable[[], Node], args=None, make_executor: Callable[[], Executor] = SingleThreadedExecutor
) -> None:
    """Initialise rclpy, spin the node on its executor, and shut down cleanly on Ctrl-C.

    A node that cannot start with its parameters (BadParameters) logs "bad parameters: <why>"
    as fatal and the process exits with status 2. An error a callback raises once the context is
    shut down is part of the shutdown (logged, status 0); one raised while it is up ends the process
    with its traceback.
    """
    rclpy.init(args=args)
    node = None
    bad = None
    try:
        node = make_node()
        executor = make_executor()
        executor.add_node(node)
        executor.spin()
    except BadParameters as error:
        bad = error
        _logger(make_node).fatal(f"bad parameters: {error}")
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as error:
        if rclpy.ok():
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


def _logger(make_node: Callable[[], Node]):
    return rclpy.logging.get_logger(getattr(make_node, "__name__", "node"))
