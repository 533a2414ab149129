"""`tray-transport sample-run`: the mock driver executing a sample trajectory, checked end to end.

Starts mock_ur5e_driver_node in its own process on loopback DDS, sends a minimum-jerk move
of the tray from the paper's start pose to its goal pose, records /joint_states and reports
how closely the published states follow the controller's interpolation, and where the tray
ends up. This is the project's main job until the full workcell demo exists.
"""

from __future__ import annotations

import signal
import subprocess
import sys

import numpy as np
import rclpy

from tray_transport.model.robot import TrayRobot, level_tray_pose
from tray_transport.model.trajectory import minimum_jerk, sample
from tray_transport.resources import CONFIG_DIR
from tray_transport.ros.driver_client import DriverClient, spin_in_background, wait_until
from tray_transport.ros.environment import isolated_ros_environment

PAPER_GOAL = (0.15, 0.80, 0.20)  # m in `base`, tray level


def run_sample(duration: float = 2.0, out=print) -> dict:
    """Run the sample and return its measurements (also printed through `out`)."""
    env = isolated_ros_environment()
    out(f"DDS: discovery {env['ROS_AUTOMATIC_DISCOVERY_RANGE']}, domain {env['ROS_DOMAIN_ID']}")
    driver = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "tray_transport.ros.mock_ur5e_driver_node",
            "--ros-args",
            "--params-file",
            str(CONFIG_DIR / "mock_ur5e_driver.yaml"),
        ],
    )
    rclpy.init()
    node = rclpy.create_node("tray_transport_sample_run")
    executor, _ = spin_in_background(node)
    try:
        client = DriverClient(node)
        q_start = client.wait_for_joint_state(timeout=30.0)
        robot = TrayRobot()
        q_goal = robot.ik_tray_nearest(level_tray_pose(PAPER_GOAL), seed=q_start)
        trajectory = minimum_jerk(robot.joint_names, q_start, q_goal, duration)
        out(f"sending a {duration:.2f} s minimum-jerk move of the tray to {PAPER_GOAL} m in base")
        start_ns = client.send(trajectory.with_start_state(q_start), start_in=0.5)
        end_ns = start_ns + int((duration + 0.2) * 1e9)
        wait_until(node, end_ns + int(0.1e9))
        stamps, positions, _ = client.record.between(start_ns, end_ns)
        expected, _, _ = sample(trajectory.with_start_state(q_start), (stamps - start_ns) * 1e-9)
        tracking_error = float(np.abs(positions - expected).max())
        final_pose = robot.tray_pose(positions[-1])
        result = {
            "joint_states_received": int(len(stamps)),
            "publish_rate_hz": float((len(stamps) - 1) / ((stamps[-1] - stamps[0]) * 1e-9)),
            "max_tracking_error_rad": tracking_error,
            "final_tray_position_m": final_pose[:3, 3].round(6).tolist(),
            "final_position_error_m": float(np.linalg.norm(final_pose[:3, 3] - PAPER_GOAL)),
        }
        for key, value in result.items():
            out(f"  {key}: {value}")
        return result
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
        driver.send_signal(signal.SIGINT)
        try:
            driver.wait(timeout=10)
        except subprocess.TimeoutExpired:
            driver.kill()
