"""Test-session set-up: DDS on loopback and a ROS domain of this test process's own.

This runs before any test module imports rclpy; processes the tests start inherit it. The test
folders are packages under test/, which pytest puts on sys.path (setup.cfg: pythonpath), so a
test imports the helpers and other tests as `helpers.ros`, `ros.test_planner_node`, ...
"""

import pytest

from tray_transport.ros.environment import isolated_ros_environment

isolated_ros_environment()  # ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, a free ROS_DOMAIN_ID


@pytest.fixture(scope="module")
def ros_node(request):
    """An rclpy node of this test module, spinning in the background; rclpy shut down after."""
    import rclpy

    from tray_transport.ros.driver_client import spin_in_background

    rclpy.init()
    node = rclpy.create_node("test_" + request.module.__name__.rsplit(".", 1)[-1])
    executor, _ = spin_in_background(node)
    yield node
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()
