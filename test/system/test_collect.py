"""`tray-transport collect` on the mock workcell: recorded executions, and resuming after a crash."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from helpers.tf import pose_in
from tray_transport.data.collection import CollectionGrid
from tray_transport.data.recording import read_bag
from tray_transport.model.description import RobotConfig, urdf_xml
from tray_transport.model.robot import TrayRobot
from tray_transport.resources import DEFAULT_COLLECTION_GRID

TRAJECTORY_TOPIC = "/scaled_joint_trajectory_controller/joint_trajectory"


def collect_command(out, grid_path):
    return [
        sys.executable,
        "-m",
        "tray_transport.apps.cli",
        "collect",
        "--start-mock",
        "--out",
        str(out),
        "--grid",
        str(grid_path),
    ]


def manifest(out):
    path = out / "manifest.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.exists() else []


def kill_9_when_recorded(out, grid_path, records: int, then: float = 0.0) -> tuple[list[str], list[str]]:
    """Runs the collector until the manifest holds `records` executions, waits `then` s, kills it
    and the nodes it started (kill -9 of the process group); returns the ids recorded and the
    partial bags left."""
    process = subprocess.Popen(
        collect_command(out, grid_path), start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT
    )
    deadline = time.monotonic() + 240
    while len(manifest(out)) < records and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    time.sleep(then)
    os.killpg(process.pid, signal.SIGKILL)
    process.wait()
    return [r["id"] for r in manifest(out)], sorted(p.name for p in (out / "bags").glob("*.partial"))


@pytest.fixture(scope="module")
def collection(tmp_path_factory):
    """One setting, 3 executions per direction, the cube: 12 executions (6 object-free for the
    detector's calibration, then 6 with the cube). Killed twice (kill -9): mid-execution after 3,
    and as soon as the manifest holds the 6 of the calibration (the block's end, where the
    detector builds its references); then resumed to the end."""
    root = tmp_path_factory.mktemp("collect")
    raw = yaml.safe_load(DEFAULT_COLLECTION_GRID.read_text())
    raw.pop("arcs", None)  # lines only
    raw.update(acceleration_limits=[2.5], jerk_limits=[10.0], executions_per_direction=3, objects=raw["objects"][:1])
    grid_path = root / "grid.yaml"
    grid_path.write_text(yaml.safe_dump(raw))
    out = root / "out"
    wall_start = time.time_ns()
    kills = [
        kill_9_when_recorded(out, grid_path, 3, then=0.3),  # into the next execution, its bag half written
        kill_9_when_recorded(out, grid_path, 6),
    ]
    resumed = subprocess.run(collect_command(out, grid_path), capture_output=True, text=True, timeout=300)
    return CollectionGrid.load(grid_path), out, kills, resumed, (wall_start, time.time_ns())


def test_resume_after_kill_9_loses_at_most_the_execution_in_flight(collection):
    grid, out, kills, resumed, _ = collection
    assert resumed.returncode == 0, resumed.stdout[-3000:] + resumed.stderr[-3000:]
    (first, first_partial), (second, second_partial) = kills
    assert 3 <= len(first) < 6 <= len(second) < 12
    assert second[: len(first)] == first  # kept, not redone
    assert len(first_partial) <= 1 and len(second_partial) <= 1  # the one bag in flight, discarded on resume
    assert f"{len(second)} already recorded" in resumed.stdout
    records = manifest(out)
    assert [r["id"] for r in records[: len(second)]] == second
    assert sorted(r["id"] for r in records) == sorted(e.id for e in grid.executions())  # each exactly once
    assert not list((out / "bags").glob("*.partial"))
    for record in records:
        assert (out / record["bag"]).is_dir()


def test_bag_holds_the_planned_trajectory_the_audio_and_the_joint_states(collection):
    grid, out, *_ = collection
    record = next(r for r in manifest(out) if r["purpose"] == "object" and r["direction"] == "out")
    messages = list(read_bag(out / record["bag"]))
    topics = {topic for topic, _, _ in messages}
    assert {"/audio/contact_mic", "/joint_states", TRAJECTORY_TOPIC} <= topics  # the microphone via mic_capture_node
    (planned,) = [m for t, _, m in messages if t == TRAJECTORY_TOPIC]
    robot = TrayRobot()
    final = np.array(planned.points[-1].positions)
    np.testing.assert_allclose(robot.tray_pose(final)[:3, 3], grid.line_goal, atol=1e-6)  # the line's end
    audio = [m for t, _, m in messages if t == "/audio/contact_mic"]
    frames = [len(m.data) for m in audio]
    starts = [m.first_sample_index for m in audio]
    assert np.all(np.diff(starts) == frames[:-1])  # gapless
    covered = sum(frames) / audio[0].sample_rate
    recorded_for = grid.start_delay + record["duration_s"] + grid.settle_time
    assert covered == pytest.approx(recorded_for, abs=0.1)
    states = [m for t, _, m in messages if t == "/joint_states"]
    assert len(states) == pytest.approx(500 * recorded_for, rel=0.05)  # 500 Hz throughout


def test_every_bag_replays_the_execution_whole_at_wall_clock_log_times(collection):
    """TF, the robot description and the truth beside what the detector heard, in every bag (the
    latched ones too, published once when the driver started), logged at the wall clock of the run."""
    _, out, _, _, (wall_start, wall_end) = collection
    robot = TrayRobot()
    for record in manifest(out):
        messages = list(read_bag(out / record["bag"]))
        by_topic = {}
        for topic, log_ns, message in messages:
            by_topic.setdefault(topic, []).append(message)
            assert wall_start <= log_ns <= wall_end, (record["id"], topic)  # not the simulated clock's 1970
        (description,) = by_topic["/robot_description"]
        assert description.data == urdf_xml(RobotConfig.load())
        (static,) = by_topic["/tf_static"]
        assert {(t.header.frame_id, t.child_frame_id) for t in static.transforms} >= {("base_link", "base")}
        # /tf throughout the motion (50 Hz of wall time: sparser in fast mode's simulated time), each
        # stamped as a recorded joint state and placing the tray where the kinematics put it for it.
        states = {(s.header.stamp.sec, s.header.stamp.nanosec): s for s in by_topic["/joint_states"]}
        moving = by_topic["/tf"]

        def stamp_of(tf):
            return tf.transforms[0].header.stamp.sec, tf.transforms[0].header.stamp.nanosec

        stamps_ns = np.array([sec * 10**9 + nsec for sec, nsec in map(stamp_of, moving)])
        end_ns = record["start_ns"] + record["duration_s"] * 1e9
        assert stamps_ns[0] <= record["start_ns"] and stamps_ns[-1] >= end_ns
        assert np.max(np.diff(stamps_ns)) <= 0.25e9

        matched = [tf for tf in moving if stamp_of(tf) in states]
        assert len(matched) >= len(moving) - 2, record["id"]  # the first may be of a state before the bag opened
        for tf in matched[:: max(1, len(matched) // 5)]:
            state = states[stamp_of(tf)]
            q = np.array(state.position)[[list(state.name).index(n) for n in robot.joint_names]]
            tray = pose_in(static.transforms + tf.transforms, "base_link", "tray")
            np.testing.assert_allclose(tray, robot.tray_pose(q, "base_link"), atol=1e-6)
        truth = by_topic["/mock/object_truth"]
        if record["object"] is None:
            assert all(len(t.displacement_mm) == 0 for t in truth)
            assert "/mock/slip_onsets" not in by_topic and "/slip_events" not in by_topic
        else:
            assert truth[-1].displacement_mm[0] == pytest.approx(record["displacement_mm"][0], abs=0.5)
            assert len(by_topic["/mock/slip_onsets"]) == len(record["truth_onsets_s"])
            assert len(by_topic.get("/slip_events", [])) >= len(record["heard"])
        objects = [m for array in by_topic["/markers"] for m in array.markers if m.ns == "objects"]
        assert len(objects) >= (25 if record["object"] else 0)


def test_manifest_has_the_slip_heard_and_the_ground_truth(collection):
    _, out, _, resumed, _ = collection
    records = manifest(out)
    free = [r for r in records if r["object"] is None]
    cube = [r for r in records if r["object"] is not None]
    assert all(not r["truth_onsets_s"] and not r["heard"] for r in free)
    # a_lim 2.5 m/s^2 > mu_s g = 2.06 m/s^2: the cube slides every time, and the detector hears it.
    assert all(r["truth_onsets_s"] for r in cube)
    heard = [r for r in cube if r["heard"]]
    detector_log = (out / "logs" / "slip_detector.log").read_text()[-3000:]
    assert len(heard) >= len(cube) - 1, (
        f"{len(heard)} of {len(cube)} heard; the resumed collection said:\n"
        f"{resumed.stdout[-3000:]}\nand its detector:\n{detector_log}"
    )
    errors = [abs(r["heard"][0]["onset_s"] - r["truth_onsets_s"][0]) for r in heard]
    assert np.median(errors) <= 0.005


def test_kill_stops_the_nodes_it_started_and_keeps_what_was_recorded(tmp_path):
    raw = yaml.safe_load(DEFAULT_COLLECTION_GRID.read_text())
    raw.pop("arcs", None)  # lines only
    raw.update(acceleration_limits=[2.5], jerk_limits=[10.0], executions_per_direction=3, objects=[])
    grid_path = tmp_path / "grid.yaml"
    grid_path.write_text(yaml.safe_dump(raw))
    out = tmp_path / "out"
    command = subprocess.Popen(collect_command(out, grid_path), stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    deadline = time.monotonic() + 240
    while not manifest(out) and command.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    children = subprocess.run(["pgrep", "-P", str(command.pid)], capture_output=True, text=True).stdout.split()
    assert len(children) >= 3  # driver, mic capture, detector
    command.send_signal(signal.SIGTERM)
    assert command.wait(timeout=60) == 130
    alive = [
        pid
        for pid in children
        if os.path.exists(f"/proc/{pid}") and "zombie" not in open(f"/proc/{pid}/status").read().lower()
    ]
    assert not alive, f"nodes left running: {alive}"
    assert manifest(out) and all((out / r["bag"]).is_dir() for r in manifest(out))
