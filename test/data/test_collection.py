"""Data-collection lines: Ruckig profiles against the paper's Fig. 3, and their joint trajectories."""

import numpy as np
import pytest

from tray_transport.data.collection import line_joint_trajectory, straight_line_profile
from tray_transport.model.robot import TrayRobot, level_tray_pose
from tray_transport.model.trajectory import sample, validate

START, GOAL = (0.20, 0.60, 0.20), (-0.30, 0.60, 0.20)


def test_fig3_trial_speed_and_acceleration_at_0294_s():
    profile = straight_line_profile(START, GOAL, 2.5, 10.0)
    velocity, acceleration = profile.at(0.294)
    assert np.linalg.norm(velocity) == pytest.approx(0.4225, abs=5e-4)  # the paper: 0.423 m/s
    assert np.linalg.norm(acceleration) == pytest.approx(2.5, abs=1e-9)
    # Along the line, horizontal, and at rest at both ends.
    direction = np.subtract(GOAL, START) / 0.5
    np.testing.assert_allclose(np.cross(velocity, direction), 0.0, atol=1e-12)
    np.testing.assert_allclose(profile.velocities[[0, -1]], 0.0, atol=1e-9)
    np.testing.assert_allclose(profile.positions[-1], GOAL, atol=1e-9)
    assert np.abs(np.diff(profile.accelerations, axis=0)).max() / 0.002 <= 10.0 + 1e-6  # jerk limit


def test_joint_trajectory_follows_the_line_with_the_tray_level_as_executed():
    robot = TrayRobot()
    q_start = robot.ik_tray_nearest(level_tray_pose(START), seed=[1.46, -2.49, -1.75, -0.48, -1.57, -3.03])
    profile = straight_line_profile(START, GOAL, 2.0, 4.0)
    trajectory = line_joint_trajectory(robot, profile, q_start)
    validate(trajectory, robot.joint_names, robot.lower, robot.upper, robot.velocity_limit)
    executed = trajectory.with_start_state(q_start)
    times = np.linspace(0.0, executed.duration, 700)
    q, qd, _ = sample(executed, times)
    planned = np.column_stack([np.interp(times, profile.times, profile.positions[:, i]) for i in range(3)])
    poses = [robot.tray_pose(x) for x in q]
    np.testing.assert_allclose([p[:3, 3] for p in poses], planned, atol=1e-5)
    assert min(p[2, 2] for p in poses) > 1 - 1e-9  # level all along
    speeds = [np.linalg.norm(robot.point_velocity(x, v)) for x, v in zip(q, qd)]
    np.testing.assert_allclose(speeds, np.interp(times, profile.times, profile.speed()), atol=2e-3)


def test_grid_from_config_runs_every_setting_and_chains_the_moves():
    from tray_transport.data.collection import CollectionGrid
    from tray_transport.resources import DEFAULT_COLLECTION_GRID

    grid = CollectionGrid.load(DEFAULT_COLLECTION_GRID)
    runs = [r for r in grid.executions() if r.kind == "line"]  # the arcs: test_collection_arcs.py
    settings = grid.settings()
    assert len(settings) == len(grid.acceleration_limits) * len(grid.jerk_limits)
    per_setting = (
        2 * grid.executions_per_direction * (1 + len(grid.objects)) + 2 * grid.object_free_checks_per_direction
    )
    assert len(runs) == len(settings) * per_setting
    assert len({r.id for r in runs}) == len(runs)  # ids name bags and manifest lines
    # Every execution starts where the one before ended: out and back alternate.
    assert [r.direction for r in runs[:4]] == ["out", "back", "out", "back"]
    for a_lim, j_lim in settings:
        mine = [r for r in runs if (r.acceleration_limit, r.jerk_limit) == (a_lim, j_lim)]
        purposes = [r.purpose for r in mine]
        # The detector is calibrated on a setting's object-free runs before any object run.
        assert purposes.index("object") > max(i for i, p in enumerate(purposes) if p == "calibration")
        assert {r.object.material for r in mine if r.object} == {"PLA", "glass"}
    back = grid.profile(runs[1])
    np.testing.assert_allclose(back.positions[0], GOAL, atol=1e-12)
    np.testing.assert_allclose(back.positions[-1], START, atol=1e-9)


def test_grid_refuses_bad_settings(tmp_path):
    import yaml

    from tray_transport.data.collection import CollectionGrid
    from tray_transport.resources import DEFAULT_COLLECTION_GRID

    raw = yaml.safe_load(DEFAULT_COLLECTION_GRID.read_text())
    for field, value, words in [
        ("jerk_limits", [0.0, 1.0], "jerk_limits"),
        ("acceleration_limits", [], "acceleration_limits"),
        ("executions_per_direction", 2, "executions_per_direction"),
    ]:
        bad = dict(raw, **{field: value})
        path = tmp_path / f"{field}.yaml"
        path.write_text(yaml.safe_dump(bad))
        with pytest.raises(ValueError, match=words):
            CollectionGrid.load(path)
