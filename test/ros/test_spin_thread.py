"""SpinThread: a node spun on a thread of its own is destroyed only once nothing
waits on it or runs its callbacks.

rclpy 7.1's Executor.shutdown() returns at once and frees the guard conditions a spinning thread is
about to wait on; that thread then waits forever, and destroying its node crashed the mock driver on
Ctrl-C (SIGSEGV) about once in a hundred stops. The stress test repeats the driver's own teardown
(a multi-threaded executor on a thread, a timer's callbacks on its pool, the context shut down, then
destroy) 40 times in a fresh process, and no callback may run on a node being destroyed."""

import subprocess
import sys
import textwrap
import threading
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor

from tray_transport.ros.processes import node_environment
from tray_transport.ros.spin_thread import WAKE_UP_S, SpinThread


def test_stop_leaves_the_executor_within_a_wake_up_and_shuts_it_down():
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node("spun", context=context)
        ticks = []
        node.create_timer(0.01, lambda: ticks.append(time.monotonic()))
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        spin = SpinThread(executor, "spun")
        time.sleep(0.3)
        began = time.monotonic()
        assert spin.stop()
        assert time.monotonic() - began < WAKE_UP_S + 0.5
        count = len(ticks)
        assert count > 10, "the timer did not run while spun"
        time.sleep(0.1)
        assert len(ticks) == count, "callbacks ran after stop()"
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_stop_refuses_while_a_callback_is_still_running():
    context = rclpy.Context()
    rclpy.init(context=context)
    release, entered = threading.Event(), threading.Event()

    def blocking():
        entered.set()
        release.wait(5.0)

    try:
        node = rclpy.create_node("blocked", context=context)
        timer = node.create_timer(0.01, blocking)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        spin = SpinThread(executor, "blocked")
        assert entered.wait(5.0)
        timer.cancel()
        assert not spin.stop(timeout=0.2), "stop() claimed the thread left while its callback ran"
        release.set()
        assert spin.stop(timeout=5.0)
        node.destroy_node()
    finally:
        release.set()
        rclpy.try_shutdown(context=context)


TEARDOWN = textwrap.dedent(
    """
    import time
    import rclpy
    from rclpy.callback_groups import ReentrantCallbackGroup
    from rclpy.executors import MultiThreadedExecutor
    from tray_transport.ros.spin_thread import SpinThread

    for round in range(40):
        context = rclpy.Context()
        rclpy.init(context=context)
        node = rclpy.create_node("torn_down", context=context)
        node.create_timer(0.001, lambda: time.sleep(0.002), callback_group=ReentrantCallbackGroup())
        executor = MultiThreadedExecutor(num_threads=3, context=context)
        executor.add_node(node)
        spin = SpinThread(executor, "torn down")
        time.sleep(0.02)
        rclpy.try_shutdown(context=context)  # what rclpy's signal thread does on Ctrl-C
        assert spin.stop()
        node.destroy_node()
    print("torn down 40 times", flush=True)
    """
)


def test_a_multi_threaded_node_is_torn_down_after_shutdown_without_crashing():
    result = subprocess.run(
        [sys.executable, "-c", TEARDOWN], capture_output=True, text=True, timeout=120, env=node_environment()
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "torn down 40 times" in result.stdout
    # rclpy's word for a callback that ran on an entity already being destroyed (what `executor.shutdown();
    # thread.join(); node.destroy_node()` gave here in every run of 200 rounds).
    assert "Destroyable" not in result.stdout + result.stderr, result.stderr[-2000:]
