"""The offline slip-onset pipeline: spectrogram geometry, the noisereduce finding, onsets vs ground truth."""

import numpy as np
import pytest

from tray_transport.data.collection import line_joint_trajectory, straight_line_profile
from tray_transport.hearing.onset import OnsetDetector, sliding_features
from tray_transport.hearing.spectrogram import binned_spectrogram, plot_onset, trial_spectrogram
from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import TrayRobot, level_tray_pose
from tray_transport.sim.tray_physics import VibrationModel
from tray_transport.sim.workcell import run_trial

FS = 44100
LINE = ((0.20, 0.60, 0.20), (-0.30, 0.60, 0.20))
CUBE = TransportedObject("cube", (0.0, 0.0, 0.025), 0.21, 0.1, "PLA")


def test_bins_are_100_hz_wide_and_placed_by_timestamp():
    t = np.arange(FS) / FS
    tone = 0.5 * np.sin(2 * np.pi * 1000.0 * t)
    spectrogram = binned_spectrogram(tone, FS, 0.0, np.arange(0.1, 0.9, 0.002))
    assert spectrogram.log_magnitude.shape[1] == 221
    np.testing.assert_allclose(np.diff(spectrogram.frequencies), 100.0)
    assert spectrogram.frequencies[np.argmax(spectrogram.log_magnitude.mean(axis=0))] == 1000.0
    click = np.zeros(FS)
    click[int(0.5 * FS)] = 1.0  # 0.5 s after the audio start, which is 0.3 s before the motion
    bins = np.arange(0.0, 0.5, 0.002)
    energy = binned_spectrogram(click, FS, -0.3, bins).log_magnitude.sum(axis=1)
    # Each window ends one bin after its time: no bin before 0.198 s hears the click at 0.2 s,
    # and the Hann window weighs it most when it sits mid-window, in the 0.203 s bin.
    assert np.all(energy[bins < 0.198 - 1e-9] == 0.0)
    assert bins[np.argmax(energy)] == pytest.approx(0.203, abs=0.0011)


def test_noisereduce_nonstationary_ignores_the_noise_clip():
    """The finding behind the two noise methods: y_noise only acts in the stationary mode."""
    import noisereduce

    rng = np.random.default_rng(0)
    y, noise = rng.standard_normal(FS), 0.5 * rng.standard_normal(FS)
    without = noisereduce.reduce_noise(y=y, sr=FS, stationary=False)
    with_noise = noisereduce.reduce_noise(y=y, sr=FS, stationary=False, y_noise=noise)
    assert np.array_equal(without, with_noise)
    assert not np.array_equal(without, noisereduce.reduce_noise(y=y, sr=FS, stationary=True, y_noise=noise))


@pytest.fixture(scope="module")
def setting():
    robot = TrayRobot()
    seed = robot.ik_tray_nearest(level_tray_pose(LINE[0]), seed=[1.46, -2.49, -1.75, -0.48, -1.57, -3.03])
    profile = straight_line_profile(*LINE, 2.5, 10.0)  # the paper's Fig. 3 setting
    trajectory = line_joint_trajectory(robot, profile, seed)
    vibration = VibrationModel()
    run = lambda objects, s: run_trial(robot, trajectory, seed, objects, s, vibration)  # noqa: E731
    return {
        "profile": profile,
        "noise": [run([], s) for s in range(1, 6)],
        "held_out": [run([], s) for s in range(11, 14)],
        "objects": [run([CUBE], s) for s in range(21, 26)],
        "more_free": [run([], s) for s in range(31, 34)],
    }


def detector(setting, method):
    profile = setting["profile"]
    return OnsetDetector.calibrate(
        method,
        [(t.audio, t.audio_start) for t in setting["noise"]],
        [(t.audio, t.audio_start) for t in setting["held_out"]],
        FS,
        np.arange(0.0, profile.duration, 0.002),
        until=float(profile.times[np.argmax(profile.speed())]),
    )


def test_profile_method_finds_the_slip_within_5_ms_and_gives_alpha(setting, tmp_path):
    profile = setting["profile"]
    onset_detector = detector(setting, "profile")
    until = float(profile.times[np.argmax(profile.speed())])
    for trial in setting["objects"]:
        truth = trial.truth[0].slip_onsets[0]
        found = onset_detector.onset(trial.audio, trial.audio_start, until)
        assert found is not None and abs(found - truth) <= 0.005
        features = sliding_features(profile, found, CUBE.mu_s)
        assert features.alpha == pytest.approx(np.linalg.norm(features.acceleration) / (0.21 * 9.81))
        assert 0.8 < features.alpha < 1.3
    for trial in setting["more_free"]:
        assert onset_detector.onset(trial.audio, trial.audio_start, until) is None  # no false alarm
    trial = setting["objects"][0]
    figure = tmp_path / "onset.png"
    spectrogram = trial_spectrogram("profile", trial.audio, trial.audio_start, FS, onset_detector.bin_times)
    plot_onset(spectrogram, profile, onset_detector.onset(trial.audio, trial.audio_start, until), figure)
    assert figure.stat().st_size > 10_000


def test_stationary_noisereduce_method_runs_and_is_less_accurate(setting):
    profile = setting["profile"]
    until = float(profile.times[np.argmax(profile.speed())])
    errors = {}
    for method in ("profile", "stationary"):
        onset_detector = detector(setting, method)
        found = [onset_detector.onset(t.audio, t.audio_start, until) for t in setting["objects"]]
        assert all(f is not None for f in found)
        errors[method] = np.median([abs(f - t.truth[0].slip_onsets[0]) for f, t in zip(found, setting["objects"])])
    assert errors["profile"] < errors["stationary"]


def test_streaming_detector_scores_each_bin_as_offline_and_finds_the_same_onset(setting):
    from tray_transport.hearing.onset import StreamingOnset

    profile = setting["profile"]
    until = float(profile.times[np.argmax(profile.speed())])
    offline = detector(setting, "profile")
    for trial in setting["objects"][:3]:
        motion_start = int(round(-trial.audio_start * FS))  # audio sample index of the motion start
        stream = StreamingOnset(offline, motion_start, until)
        found_at_chunk = None
        for first in range(0, len(trial.audio), 1024):
            result = stream.feed(first, trial.audio[first : first + 1024])
            if result is not None and found_at_chunk is None:
                found_at_chunk = first + 1024
        expected = offline.onset(trial.audio, trial.audio_start, until)
        assert stream.onset == expected
        reference = offline.score(trial.audio, trial.audio_start)
        np.testing.assert_allclose(stream.scores, reference[: len(stream.scores)], atol=1e-9)
        # Causal: reported with the first chunk that holds the audio to the end of the second
        # (persistence) bin's window, which ends one bin after that bin: onset + 4 ms.
        needed = motion_start + int(round((expected + 0.004) * FS))
        assert needed <= found_at_chunk < needed + 1024
