"""The command-line tool's offline subcommands work (the rooms' rules: test/system/test_architecture.py)."""

import json
import subprocess
import sys

import numpy as np

from tray_transport.model.robot import TrayRobot, level_tray_pose


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "tray_transport.apps.cli", *args], capture_output=True, text=True)


def test_ik_subcommand_prints_solutions_that_reach_the_pose():
    result = run_cli("ik", "0.75", "0.30", "0.20")
    assert result.returncode == 0, result.stderr
    robot = TrayRobot()
    solutions = [json.loads(line) for line in result.stdout.splitlines()]
    assert len(solutions) >= 2
    for q in solutions:
        np.testing.assert_allclose(robot.tray_pose(q), level_tray_pose((0.75, 0.30, 0.20)), atol=1e-8)
    assert run_cli("ik", "3.0", "0", "0.2").returncode == 1


def test_plan_subcommand_plans_offline_and_refuses_bad_input(tmp_path):
    output = tmp_path / "trajectory.json"
    # The planner's own 10 s limit is not what this test is about: a loaded machine may need longer.
    result = run_cli("plan", "--mu-s", "0.30", "--output", str(output), "--max-planning-time", "300")
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["success"] and summary["min_friction_margin_m_s2"] >= 0.0
    trajectory = json.loads(output.read_text())
    assert len(trajectory["positions"]) == 32
    assert abs(trajectory["time_from_start"][-1] - summary["duration_s"]) < 1e-4  # printed to 4 decimals
    refused = run_cli("plan", "--mu-s", "2.5")
    assert refused.returncode == 2 and "mu_s must be in (0, 2]" in refused.stderr
