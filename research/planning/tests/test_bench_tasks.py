"""The general benchmark's tasks lie in the ranges issue #18 asks for and pass the request checks."""

import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "bench"))
import bench_planner_general as bench  # noqa: E402
from tray_transport.robot import TrayRobot  # noqa: E402
from tray_transport.transport_request import build_problem  # noqa: E402


def test_general_tasks_span_the_asked_ranges():
    robot = TrayRobot()
    tasks, rejected = bench.general_tasks(robot, 12, seed=18)
    assert len(tasks) == 12
    for task in tasks:
        assert 0.25 <= task.distance <= 1.0
        assert 0.05 <= task.start[2] <= 0.5 and 0.05 <= task.goal[2] <= 0.5
        assert abs(task.goal_yaw - task.start_yaw) <= math.pi
        assert 1 <= len(task.objects) <= 4
        for obj in task.objects:
            assert math.hypot(obj.centroid[0], obj.centroid[1]) <= 0.10 + 1e-12
            assert 0.12 <= obj.mu_s <= 0.40
        problem = build_problem(task.request(), robot, None, np.array(task.ik_seed), {}, None)
        line = bench.level_line_configurations(robot, task, problem.q_start)
        np.testing.assert_allclose(line[-1], problem.q_goal, atol=1e-6)
        np.testing.assert_allclose(robot.tray_pose(problem.q_goal)[:3, 3], task.goal, atol=1e-9)
    assert {t.start_frame for t in tasks} | {t.goal_frame for t in tasks} == {"base", "base_link"}
    assert any(bench.line_distance_to_axis(t.start, t.goal) < bench.NEAR_BASE for t in tasks)
    assert any(t.start[0] < 0 for t in tasks) and any(t.start[0] > 0 for t in tasks)


def test_level_tray_bound_is_the_bang_bang_time():
    task = bench.paper_tasks()[1]
    distance = float(np.linalg.norm(bench.PAPER_GOAL - bench.PAPER_START))
    assert math.isclose(bench.level_tray_bound(task), 2 * math.sqrt(distance / (0.21 * 9.81)))
