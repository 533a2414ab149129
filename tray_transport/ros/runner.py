"""The one `main()` every node shares: spin until Ctrl-C or shutdown, then clean up."""

from __future__ import annotations

from collections.abc import Callable

import rclpy
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node


def run_node(
    make_node: Callable[[], Node], args=None, make_executor: Callable[[], Executor] = SingleThreadedExecutor
) -> None:
    """Initialise rclpy, spin the node on its executor, and shut down cleanly on Ctrl-C."""
    rclpy.init(args=args)
    node = None
    try:
        node = make_node()
        executor = make_executor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
