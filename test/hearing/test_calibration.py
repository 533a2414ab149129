"""Per-trajectory noise references (tray_transport.hearing.calibration) without ROS.

Audio is white noise at 44.1 kHz; a "slip" is broadband noise 12 dB above it from a known time. The
leave-one-out threshold is checked against the scores recomputed here by hand, the stored files
against a reload, and the store against a crash between writing and renaming.
"""

import numpy as np
import pytest

from tray_transport.hearing.calibration import (
    MIN_CALIBRATION_EXECUTIONS,
    BuildOutcome,
    CalibrationExecution,
    ReferenceStore,
    align_to_motion,
    build_reference,
    trajectory_key,
)
from tray_transport.hearing.onset import NoiseProfile, StreamingOnset, band_score
from tray_transport.hearing.spectrogram import binned_spectrogram

FS = 44100
BINS = np.arange(0.0, 0.6, 0.002)  # s from the motion start
UNTIL = 0.5  # s


def object_free(seed: int, seconds: float = 0.65) -> np.ndarray:
    return (0.01 * np.random.default_rng(seed).standard_normal(int(seconds * FS))).astype(np.float32)


def execution(seed: int) -> CalibrationExecution:
    return CalibrationExecution(object_free(seed), FS, BINS, UNTIL)


def test_trajectory_key_depends_on_points_and_names_only():
    names = ["a", "b"]
    key = trajectory_key(names, [[0.0, 1.0], [0.5, 1.5]], [(0, 0), (1, 500)])
    assert key == trajectory_key(names, [(0.0, 1.0), (0.5, 1.5)], [(0, 0), (1, 500)])
    assert key != trajectory_key(names, [[0.0, 1.0], [0.5, 1.5]], [(0, 0), (1, 501)])
    assert key != trajectory_key(names, [[0.0, 1.0], [0.5, 1.5000001]], [(0, 0), (1, 500)])
    assert key != trajectory_key(["b", "a"], [[0.0, 1.0], [0.5, 1.5]], [(0, 0), (1, 500)])
    assert len(key) == 16


def test_align_to_motion_starts_at_the_motion_sample():
    chunks = [(100, np.arange(100, 150, dtype=np.float32)), (150, np.arange(150, 200, dtype=np.float32))]
    assert align_to_motion(chunks, 120)[0] == 120 and len(align_to_motion(chunks, 120)) == 80
    padded = align_to_motion(chunks, 90)  # the motion began 10 samples before the first chunk
    assert np.all(padded[:10] == 0) and padded[10] == 100 and len(padded) == 110


def test_too_few_executions_build_nothing():
    result = build_reference("k", [execution(i) for i in range(MIN_CALIBRATION_EXECUTIONS - 1)], margin=1.0)
    assert result.outcome is BuildOutcome.TOO_FEW_EXECUTIONS and result.reference is None
    assert "3 or more needed" in result.message


def test_threshold_is_the_leave_one_out_maximum_plus_the_margin():
    executions = [execution(i) for i in range(4)]
    result = build_reference("k", executions, margin=0.7)
    assert result.outcome is BuildOutcome.BUILT
    spectrograms = [binned_spectrogram(e.audio, FS, 0.0, BINS) for e in executions]
    expected = max(
        band_score(NoiseProfile.from_spectrograms(spectrograms[:i] + spectrograms[i + 1 :]).zscore(s), s)[
            BINS <= UNTIL
        ].max()
        for i, s in enumerate(spectrograms)
    )
    assert result.threshold == pytest.approx(expected + 0.7)
    assert result.reference.detector.threshold == result.threshold and result.reference.until == UNTIL


def test_a_built_reference_hears_a_burst_and_not_new_object_free_audio():
    result = build_reference("k", [execution(i) for i in range(5)], margin=1.0)
    t = np.arange(int(0.65 * FS)) / FS
    slip_at = 0.2  # s
    burst = 0.04 * np.random.default_rng(7).standard_normal(len(t)) * (t >= slip_at)  # broadband, 12 dB up
    for audio, expected in ((object_free(99), None), (object_free(98) + burst.astype(np.float32), slip_at)):
        stream = StreamingOnset(result.reference.detector, 0, result.reference.until)
        stream.feed(0, audio)
        if expected is None:
            assert stream.onset is None
        else:
            assert stream.onset == pytest.approx(expected, abs=0.01)


def test_store_round_trip_and_pending_executions(tmp_path):
    store = ReferenceStore(tmp_path)
    for i in range(3):
        store.add_execution("aaaa", execution(i))
    store.add_execution("bbbb", execution(10))
    assert {k: len(v) for k, v in store.pending_executions().items()} == {"aaaa": 3, "bbbb": 1}
    read = store.read_execution(store.pending_executions()["aaaa"][0])
    np.testing.assert_array_equal(read.audio, execution(0).audio)
    assert read.sample_rate == FS and read.until == UNTIL

    results = {r.key: r for r in store.build_pending(margin=1.0)}
    assert results["aaaa"].outcome is BuildOutcome.BUILT
    assert results["bbbb"].outcome is BuildOutcome.TOO_FEW_EXECUTIONS
    assert list(store.pending_executions()) == ["bbbb"]  # kept for the next calibration
    references, skipped = ReferenceStore(tmp_path).load_references()
    assert list(references) == ["aaaa"] and skipped == []
    loaded = references["aaaa"].detector
    built = results["aaaa"].reference.detector
    np.testing.assert_array_equal(loaded.profile.mean, built.profile.mean)
    assert loaded.threshold == built.threshold and references["aaaa"].until == UNTIL


def test_a_torn_or_damaged_file_is_skipped_with_a_message(tmp_path):
    store = ReferenceStore(tmp_path)
    store.add_execution("aaaa", execution(0))
    (tmp_path / "calibration" / "aaaa_1.npz.tmp").write_bytes(b"torn")  # a crash before the rename
    (tmp_path / "broken.npz").write_bytes(b"not a zip file")
    assert {k: len(v) for k, v in store.pending_executions().items()} == {"aaaa": 1}
    references, skipped = store.load_references()
    assert references == {} and len(skipped) == 1 and "broken.npz" in skipped[0]
