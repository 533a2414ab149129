"""The node's core for hearing any motion: the kept object-free executions, the calibration built from
them, and the listeners of one execution (rehearsed reference or motion model), on the simulated
workcell's microphone (config/contact_mic.yaml) against the simulator's slip truth and the physics."""

from __future__ import annotations

import math
import multiprocessing
import threading
import time

import numpy as np
import pytest

from helpers.polling import eventually
from tray_transport.data.collection import line_joint_trajectory, straight_line_profile
from tray_transport.hearing.calibration import CalibrationExecution, build_reference
from tray_transport.hearing.detector_settings import GainEstimate
from tray_transport.hearing.execution_listener import (
    MOTION,
    REHEARSED,
    MotionHearing,
    RehearsedListener,
    rehearsed_confidence,
)
from tray_transport.hearing.execution_store import BackgroundBuild, MotionExecutionStore, StoredExecution
from tray_transport.hearing.motion_calibration import CALIBRATION_FILE, CalibrationError
from tray_transport.hearing.motion_state import object_demand
from tray_transport.hearing.onset import StreamingOnset
from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import TrayRobot, level_tray_pose
from tray_transport.model.trajectory import sample
from tray_transport.physics.tray_motion import robot_tray_motion
from tray_transport.resources import CONFIG_DIR
from tray_transport.sim.contact_mic import ContactMicConfig
from tray_transport.sim.slip_trial import render_sim_trial, simulate_physics

SEED = [1.46, -2.49, -1.75, -0.48, -1.57, -3.03]
A, B, C, D = (0.20, 0.60, 0.20), (-0.30, 0.60, 0.20), (0.10, 0.45, 0.20), (-0.20, 0.70, 0.25)
CUBE = TransportedObject("cube", (0.0, 0.0, 0.025), 0.21, 0.1, "PLA")
CHUNK = 1024
FIRST_INDEX = 123_456  # the stream's sample index of the first frame rendered


@pytest.fixture(scope="module")
def robot():
    return TrayRobot()


@pytest.fixture(scope="module")
def start(robot):
    return robot.ik_tray_nearest(level_tray_pose(A), seed=SEED)


def line(robot, p, q, a_lim, j_lim, q_start):
    return line_joint_trajectory(robot, straight_line_profile(p, q, a_lim, j_lim), q_start).with_start_state(q_start)


def render(robot, executed, objects, seed):
    """The simulated microphone over `executed`: (audio float32, audio_start s, rate, first slip onset s)."""
    physics = simulate_physics(robot, executed, objects, lead=0.2, tail=0.3)
    trial = render_sim_trial(physics, ContactMicConfig.load(CONFIG_DIR / "contact_mic.yaml"), seed=seed)
    return trial.audio.astype(np.float32) / 32768.0, trial.audio_start, trial.sample_rate, physics.first_onset()


def calibration_motions(robot, start):
    """Two out-and-back pairs of lines (four motions) from A."""
    motions, q = [], start
    for p, r, a_lim, j_lim in [(A, B, 1.5, 5.0), (B, A, 1.0, 1.0), (A, C, 2.0, 8.0), (C, A, 1.2, 3.0)]:
        motions.append(line(robot, p, r, a_lim, j_lim, q))
        q = motions[-1].positions[-1]
    return motions


@pytest.fixture(scope="module")
def store(robot, start, tmp_path_factory):
    store = MotionExecutionStore(tmp_path_factory.mktemp("detector"))
    for k in range(2):
        for i, executed in enumerate(calibration_motions(robot, start)):
            audio, audio_start, rate, _ = render(robot, executed, [], seed=100 * k + i)
            store.add(StoredExecution(f"motion{i}", executed, audio, audio_start, rate))
    return store


@pytest.fixture(scope="module")
def built(store, robot):
    return store.build(robot)


def feed(listener, audio):
    """The audio in chunks of CHUNK frames from FIRST_INDEX, then the end; the onsets reported, in order."""
    reported = []
    for begin in range(0, len(audio), CHUNK):
        reported.append(listener.feed(FIRST_INDEX + begin, audio[begin : begin + CHUNK]))
    reported.append(listener.finish())
    return [r for r in reported if r is not None]


def motion_listener(built, robot, executed, objects, audio_start, rate, hearing=None):
    hearing = hearing or MotionHearing(built.calibration, robot)
    states = hearing.states(executed, objects)
    motion_start_index = FIRST_INDEX + int(round(-audio_start * rate))
    return hearing, hearing.listener(states, objects, rate, motion_start_index)


def test_kept_executions_read_back_whole_and_the_calibration_is_built_from_all_of_them(store, built, robot, start):
    assert store.counts() == (8, 4)
    first = store.read(store.paths()[0])
    executed = calibration_motions(robot, start)[0]
    assert first.motion == "motion0" and first.sample_rate == 44100 and first.audio_start < 0
    np.testing.assert_array_equal(first.executed.positions, executed.positions)
    np.testing.assert_array_equal(first.executed.velocities, executed.velocities)
    assert built.path == store.root / CALIBRATION_FILE and built.skipped == []
    assert built.calibration.summary["executions"] == 8 and built.calibration.summary["motions"] == 4
    loaded = store.load()
    assert loaded.normalisation == built.calibration.normalisation


def test_too_few_executions_are_refused_with_the_reason_and_write_no_calibration(store, tmp_path):
    few = MotionExecutionStore(tmp_path)
    for path in store.paths()[:3]:
        few.add(store.read(path))
    executions, motions = few.counts()
    assert (executions, motions) == (3, 2) and not few.enough(executions, motions)
    assert "at least 4" in few.too_few(executions, motions)
    with pytest.raises(CalibrationError, match="at least 4"):
        few.build(TrayRobot())
    assert few.load() is None and not (tmp_path / CALIBRATION_FILE).exists()


def test_a_torn_execution_file_is_skipped_with_a_message(store, tmp_path):
    other = MotionExecutionStore(tmp_path)
    for path in store.paths():
        other.add(store.read(path))
    torn = other.folder / "motion9_0.npz"
    torn.write_bytes(store.paths()[0].read_bytes()[:300])
    result = other.build(TrayRobot())
    assert len(result.skipped) == 1 and str(torn) in result.skipped[0]
    assert result.calibration.summary["executions"] == 8


def test_a_slide_on_a_motion_never_calibrated_is_heard_at_its_onset_with_the_objects_demand_ratio(built, robot, start):
    executed = line(robot, A, (0.0, 0.50, 0.22), 3.0, 10.0, start)  # not one of the calibration's lines
    audio, audio_start, rate, truth = render(robot, executed, [CUBE], seed=9)
    assert truth is not None, "the test needs a motion on which the cube slides"
    other = TransportedObject("mug", (0.05, 0.0, 0.04), 0.9, 0.3, "ceramic")  # holds: the cube slides first
    hearing, listener = motion_listener(built, robot, executed, [other, CUBE], audio_start, rate)
    reported = feed(listener, audio)
    assert len(reported) == 1, "one event per execution"
    heard = reported[0]
    assert heard.background == MOTION and heard.sliding == CUBE and 0.0 < heard.confidence <= 1.0
    assert heard.onset_s == pytest.approx(truth, abs=0.03)
    # alpha: the cube's demand ratio ||t|| / (mu_s s) at the onset, from the executed motion's physics.
    demand = object_demand(robot, executed, heard.onset_s, [other, CUBE])
    assert heard.alpha == pytest.approx(demand.ratios[1], rel=1e-9)
    assert heard.demand_ratios == pytest.approx({"mug": demand.ratios[0], "cube": demand.ratios[1]}, rel=1e-9)
    # ... which on a level line is about |a| / (mu_s g) of the tray (the centroid 25 mm above it).
    q, qd, qdd = (x[0] for x in sample(executed, [heard.onset_s]))
    level = float(np.linalg.norm(robot_tray_motion(robot, q, qd, qdd).acceleration)) / (CUBE.mu_s * 9.81)
    assert heard.alpha == pytest.approx(level, rel=0.2)
    assert heard.alpha >= built.calibration.settings.gate_ratio
    # The execution's gain evidence went to the session, once.
    assert hearing.executions_heard == 1 and hearing.gain.bins > 0
    assert listener.finish() is None and hearing.executions_heard == 1


def test_an_object_free_motion_never_calibrated_is_not_heard_and_the_gain_is_carried(built, robot, start):
    executed = line(robot, A, (0.0, 0.50, 0.22), 3.0, 10.0, start)
    audio, audio_start, rate, _ = render(robot, executed, [], seed=10)
    hearing = MotionHearing(built.calibration, robot)
    hearing.gain = GainEstimate(1.5, 50.0)
    _, listener = motion_listener(built, robot, executed, [CUBE], audio_start, rate, hearing)
    assert listener.detector.scorer.gain == 1.5  # it starts from the session's estimate
    assert feed(listener, audio) == []
    own = listener.detector.scorer.gain_estimate()
    assert hearing.gain == GainEstimate(1.5, 50.0).merged(own) and hearing.executions_heard == 1


def test_the_rehearsed_listener_hears_what_the_reference_stream_hears_with_a_monotone_confidence(robot, start):
    executed = line(robot, A, B, 2.5, 10.0, start)
    bins = np.arange(0.0, executed.duration, 0.002)
    until = float(bins[len(bins) // 2])
    executions = []
    for seed in range(3):
        audio, audio_start, rate, _ = render(robot, executed, [], seed=seed)
        aligned = audio[int(round(-audio_start * rate)) :]
        executions.append(CalibrationExecution(aligned, rate, bins, until))
    reference = build_reference("line", executions, 1.0).reference
    audio, audio_start, rate, truth = render(robot, executed, [CUBE], seed=7)
    assert truth is not None
    configured = TransportedObject("object", (0.0, 0.0, 0.0), 0.21)
    motion_start_index = FIRST_INDEX + int(round(-audio_start * rate))
    listener = RehearsedListener(reference, motion_start_index, configured)
    stream = StreamingOnset(reference.detector, motion_start_index, reference.until)
    reported = feed(listener, audio)
    for begin in range(0, len(audio), CHUNK):
        stream.feed(FIRST_INDEX + begin, audio[begin : begin + CHUNK])
    assert len(reported) == 1 and stream.onset is not None
    heard = reported[0]
    assert heard.onset_s == stream.onset and heard.background == REHEARSED and heard.sliding == configured
    threshold = reference.detector.threshold
    assert heard.confidence == pytest.approx(1.0 - math.exp(-heard.score / threshold))
    assert rehearsed_confidence(threshold, threshold) == pytest.approx(1.0 - math.exp(-1.0))
    values = [rehearsed_confidence(s, threshold) for s in np.linspace(0.0, 10.0 * threshold, 50)]
    assert all(0.0 < v <= 1.0 for v in values) and np.all(np.diff(values) > 0)


def test_the_background_build_runs_in_a_worker_builds_again_when_asked_meanwhile_and_refuses_too_few(store, tmp_path):
    few = MotionExecutionStore(tmp_path / "few")
    few.add(store.read(store.paths()[0]))
    refused = BackgroundBuild(few, "", lambda *result: pytest.fail(f"built from one execution: {result}"))
    assert refused.request() == (False, "motion calibration not built: " + few.too_few(1, 1))
    refused.shutdown()

    kept = MotionExecutionStore(tmp_path / "kept")
    for path in store.paths():
        kept.add(store.read(path))
    results, done = [], threading.Event()

    def on_built(calibration, message, skipped):
        results.append((calibration, message, skipped))
        if len(results) == 2:
            done.set()

    build = BackgroundBuild(kept, "", on_built)
    try:
        started, message = build.request()
        assert started and "8 executions of 4 motions being built" in message and build.building
        again, message = build.request()  # while the first runs: one more build after it
        assert again and "under way" in message
        assert done.wait(300), f"two builds did not finish: {results}"
        for calibration, message, skipped in results:
            assert calibration is not None and "built in" in message and skipped == []
            assert calibration.summary["executions"] == 8
        assert eventually(lambda: not build.building, 30)
        assert (kept.root / CALIBRATION_FILE).exists()
    finally:
        build.shutdown()


def test_a_build_under_way_is_stopped_at_shutdown_without_waiting_for_it(store, tmp_path):
    """A node stopped mid-build exits at once: the worker is terminated, no file is left torn, nothing is
    reported, and a request after shutdown builds nothing."""
    kept = MotionExecutionStore(tmp_path / "kept")
    for path in store.paths():
        kept.add(store.read(path))
    results = []
    build = BackgroundBuild(kept, "", lambda *result: results.append(result))
    assert build.request()[0]
    time.sleep(1.5)  # the worker is up (spawned) and building
    began = time.monotonic()
    build.shutdown()
    assert time.monotonic() - began < 5.0
    assert multiprocessing.active_children() == [], "the worker still runs: the process would wait for it at exit"
    time.sleep(0.5)
    assert results == [] and not build.building
    assert not (kept.root / CALIBRATION_FILE).exists() and not list(kept.root.glob("*.tmp*"))
    assert build.request() == (False, "motion calibration not built: the node is shutting down")
    assert not build.building and results == []


def test_the_store_keeps_the_newest_executions_and_never_overwrites_one(store, tmp_path):
    """Beyond max_executions the oldest go; a new execution is numbered after its motion's kept ones, so it
    never overwrites a newer one whose older siblings went."""
    bounded = MotionExecutionStore(tmp_path / "bounded", max_executions=5)
    added = []
    for path in store.paths():  # 8 executions of 4 motions
        added.append(bounded.add(store.read(path)))
        time.sleep(0.01)
    kept = bounded.paths()
    assert sorted(kept) == sorted(added[-5:]) and all(p.exists() for p in added[-5:])
    before = set(kept)
    for path in store.paths()[-3:]:  # motions whose oldest execution went, whose newest is kept
        again = bounded.add(store.read(path))
        assert again not in before and again.exists() and len(bounded.paths()) == 5
        before = set(bounded.paths())
    with pytest.raises(ValueError, match="at least 4"):
        MotionExecutionStore(tmp_path / "tiny", max_executions=3)


def test_a_calibration_that_cannot_be_read_back_is_reported_and_the_build_can_run_again(store, tmp_path):
    """An error reading the built file back is reported as a failed build; raised in the pool's result thread
    it would have ended that thread, and every later build would never be reported."""
    kept = MotionExecutionStore(tmp_path / "kept")
    for path in store.paths():
        kept.add(store.read(path))
    results, done = [], threading.Event()

    def unreadable():
        raise OSError("disk gone")

    kept.load = unreadable
    build = BackgroundBuild(kept, "", lambda *result: (results.append(result), done.set()))
    try:
        assert build.request()[0]
        assert done.wait(300), "the build was never reported"
        calibration, message, _ = results[0]
        assert calibration is None and "failed: OSError: disk gone" in message
        assert eventually(lambda: not build.building, 30)
    finally:
        build.shutdown()
