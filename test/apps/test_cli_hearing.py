"""`tray-transport calibrate` and `detect` over bags of the collector's layout, against the simulator's truth.

Bags are written here as the collector writes them (AudioChunks of 1024 frames stamped at their
first sample, /joint_states, the executed trajectory stamped at the motion start), with the
realistic synthetic microphone (config/contact_mic_realistic.yaml) over collection lines.
Calibrated on object-free bags of some lines, the detector is asked about a bag of a line it
was not calibrated on where the tray physics makes the object slide, and about an object-free one.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from tray_transport_interfaces.msg import AudioChunk

from tray_transport.apps import cli
from tray_transport.data.collection import CollectionGrid, line_joint_trajectory, straight_line_profile
from tray_transport.data.recording import SENSOR_DATA_QOS, BagRecorder
from tray_transport.model.description import PAPER_START_POSITIONS
from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import TrayRobot, level_tray_pose
from tray_transport.resources import CONFIG_DIR
from tray_transport.sim.contact_mic import ContactMicConfig
from tray_transport.sim.slip_trial import render_sim_trial, simulate_physics
from tray_transport.sim.tray_physics import VibrationModel

MOTION_START_NS = 5_000_000_000
TRAJECTORY = "/scaled_joint_trajectory_controller/joint_trajectory"
CUBE = TransportedObject("cube", (0.0, 0.0, 0.025), 0.17, 0.1, "PLA")


def _line(robot, a_lim, j_lim, direction):
    grid = CollectionGrid.load(CONFIG_DIR / "collection.yaml")
    start, goal = grid.endpoints(direction)
    seed = np.array(PAPER_START_POSITIONS)
    profile = straight_line_profile(start, goal, a_lim, j_lim)
    q_start = robot.ik_tray_nearest(level_tray_pose(profile.positions[0], grid.yaw), seed=seed)
    return line_joint_trajectory(robot, profile, seed, grid.yaw).with_start_state(q_start)


def _write_bag(path, robot, executed, trial):
    stamp = lambda ns: dict(sec=int(ns // 10**9), nanosec=int(ns % 10**9))  # noqa: E731
    trajectory = JointTrajectory(joint_names=list(robot.joint_names))
    for t, q, qd, qdd in zip(executed.times, executed.positions, executed.velocities, executed.accelerations):
        point = JointTrajectoryPoint(positions=q.tolist(), velocities=qd.tolist(), accelerations=qdd.tolist())
        point.time_from_start.sec, point.time_from_start.nanosec = int(t), int(round((t % 1) * 1e9))
        trajectory.points.append(point)
    trajectory.header.stamp.sec, trajectory.header.stamp.nanosec = stamp(MOTION_START_NS).values()
    state = JointState(name=list(robot.joint_names), position=executed.positions[0].tolist())
    state.header.stamp.sec, state.header.stamp.nanosec = stamp(MOTION_START_NS - 2_000_000).values()
    with BagRecorder(path) as bag:
        bag.add_topic("/audio/contact_mic", "tray_transport_interfaces/msg/AudioChunk", SENSOR_DATA_QOS)
        bag.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        bag.add_topic(TRAJECTORY, "trajectory_msgs/msg/JointTrajectory")
        bag.write("/joint_states", MOTION_START_NS - 2_000_000, serialize_message(state))
        bag.write(TRAJECTORY, MOTION_START_NS, serialize_message(trajectory))
        audio = trial.audio.astype(np.float32) / 32768.0
        for begin in range(0, len(audio), 1024):
            chunk = AudioChunk(sample_rate=trial.sample_rate, channels=1, first_sample_index=100_000 + begin)
            at = MOTION_START_NS + int(round((trial.audio_start + begin / trial.sample_rate) * 1e9))
            chunk.header.stamp.sec, chunk.header.stamp.nanosec = stamp(at).values()
            chunk.data = audio[begin : begin + 1024].tolist()
            bag.write("/audio/contact_mic", at, serialize_message(chunk))


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    robot = TrayRobot()
    folder = tmp_path_factory.mktemp("bags")
    config = dataclasses.replace(
        ContactMicConfig.load(CONFIG_DIR / "contact_mic_realistic.yaml"), knock_rate_hz=0.0, noise_burst_rate_hz=0.0
    )
    free = []
    for k, (a_lim, j_lim) in enumerate([(1.0, 3.0), (2.0, 5.0), (3.0, 10.0), (1.5, 20.0)]):
        for direction in ("out", "back"):
            executed = _line(robot, a_lim, j_lim, direction)
            physics = simulate_physics(robot, executed, [], lead=0.2, tail=0.3)
            path = folder / f"free_{k}_{direction}"
            _write_bag(path, robot, executed, render_sim_trial(physics, config, seed=10 * k + len(free)))
            free.append(path)
    executed = _line(robot, 2.5, 8.0, "out")  # a line the calibration did not hear
    physics = simulate_physics(robot, executed, [CUBE], VibrationModel(), lead=0.2, tail=0.3)
    assert physics.slid, "the test needs a line on which the cube slides"
    slide = folder / "slide"
    _write_bag(slide, robot, executed, render_sim_trial(physics, config, seed=99, sbr_db=0.0))
    quiet = folder / "quiet"
    free_run = simulate_physics(robot, executed, [], lead=0.2, tail=0.3)
    _write_bag(quiet, robot, executed, render_sim_trial(free_run, config, seed=98))
    return {"free": free, "slide": slide, "quiet": quiet, "onset": physics.first_onset()}


def test_calibrate_then_detect_hears_the_slide_at_its_onset_and_nothing_in_object_free_audio(bags, tmp_path, capsys):
    out = tmp_path / "calibration"
    assert cli.main(["calibrate", "--out", str(out), *map(str, bags["free"])]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["executions"] == len(bags["free"]) and (out / "slip_calibration.npz").exists()

    code = cli.main(
        ["detect", "--calibration", str(out), "--mu-s", str(CUBE.mu_s), "--object-name", "cube"]
        + [str(bags["slide"]), str(bags["quiet"])]
    )
    lines = [json.loads(line) for line in capsys.readouterr().out.strip().splitlines()]
    assert code == 0 and [line["bag"] for line in lines] == [str(bags["slide"]), str(bags["quiet"])]
    heard, quiet = lines
    assert heard["onset_s"] == pytest.approx(bags["onset"], abs=0.015)
    assert 0.0 < heard["confidence"] <= 1.0 and heard["speed"] >= 0.0
    # alpha is the cube's demand ratio ||t|| / (mu_s a.n) at the onset: on a level line ~ |a| / (mu_s g) <= ~1.
    assert 0.2 < heard["alpha"] < 1.6 and heard["demand_ratios"] == {"cube": heard["alpha"]}
    assert quiet["onset_s"] is None and quiet["alpha"] is None


def test_a_bag_without_a_trajectory_is_reported_and_the_others_still_scored(bags, tmp_path, capsys):
    out = tmp_path / "calibration"
    assert cli.main(["calibrate", "--out", str(out), *map(str, bags["free"])]) == 0
    capsys.readouterr()
    empty = tmp_path / "empty"
    with BagRecorder(empty) as bag:
        bag.add_topic("/joint_states", "sensor_msgs/msg/JointState")
    assert cli.main(["detect", "--calibration", str(out), str(empty), str(bags["quiet"])]) == 1
    first, second = (json.loads(line) for line in capsys.readouterr().out.strip().splitlines())
    assert "no executed trajectory" in first["error"] and second["onset_s"] is None


def test_detect_without_a_calibration_says_so(tmp_path, capsys):
    assert cli.main(["detect", "--calibration", str(tmp_path), str(tmp_path)]) == 1
    assert "calibration" in capsys.readouterr().err
