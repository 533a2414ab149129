"""The pure checks behind the detector's and mic_capture's input handling (issue #14).

A forged first_sample_index is a restart or refused, not 1.8e19 missing frames; a stamp
from the future cannot stop a stream for good; the kept audio is bounded in frames whatever
the chunk size; a trajectory with nothing to hear is refused with the reason; a recording
folder set at run time stays under the recordings root.
"""

import os
import tracemalloc

import numpy as np
import pytest

from tray_transport.data.recording import folder_under
from tray_transport.hearing.onset import listening_bins
from tray_transport.hearing.sources import AudioBlock, Rechunker, frames_to_ns
from tray_transport.hearing.stream_check import (
    MAX_AUDIO_GAP_S,
    MAX_SAMPLE_INDEX,
    AudioStreamCheck,
    BadAudio,
    RecentAudio,
)
from tray_transport.model.trajectory import JointTrajectoryData, TrajectoryRejected, minimum_jerk

FS = 44100
T0 = 10**12
JOINTS = tuple(f"j{i}" for i in range(6))


def stamp(index: int) -> int:
    return T0 + frames_to_ns(index, FS)


# first_sample_index and stamps ------------------------------------------------------------------
def test_a_forward_jump_beyond_the_sane_gap_is_a_restart_not_missing_frames():
    check = AudioStreamCheck(FS, 1)
    ok = np.zeros(1024, dtype=np.float32)
    limit = int(round(MAX_AUDIO_GAP_S * FS))
    assert check.max_gap_frames == limit == 2_646_000  # 60 s
    check.check(stamp(0), FS, 1, 0, ok)
    within = check.check(stamp(1024 + limit), FS, 1, 1024 + limit, ok)  # exactly the largest dropout
    assert within.gap == limit and not within.restarted
    next_index = 1024 + limit + 1024
    beyond = check.check(stamp(next_index + limit + 1), FS, 1, next_index + limit + 1, ok)
    assert beyond.restarted and beyond.gap == 0 and "jumped 2646001 frames ahead, over 60 s" in beyond.reason
    # The stream goes on from the new index, contiguous.
    after = check.check(stamp(next_index + limit + 1 + 1024), FS, 1, next_index + limit + 1 + 1024, ok)
    assert after.gap == 0 and not after.restarted


def test_the_reported_forged_index_is_refused_and_the_stream_goes_on():
    check = AudioStreamCheck(FS, 1)
    ok = np.zeros(1024, dtype=np.float32)
    check.check(stamp(0), FS, 1, 0, ok)
    for forged in (2**64 - 1, MAX_SAMPLE_INDEX - 1023):  # the last 1023 frames cannot hold 1024
        with pytest.raises(BadAudio, match=f"first_sample_index {forged}: its 1024 frames run past"):
            check.check(stamp(1024), FS, 1, forged, ok)
    assert check.check(stamp(1024), FS, 1, 1024, ok).gap == 0
    far = check.check(stamp(2048), FS, 1, MAX_SAMPLE_INDEX - 1024, ok)  # the last chunk the range holds
    assert far.restarted and far.gap == 0


def test_a_chunk_stamped_in_the_future_stops_the_stream_only_until_restart_after():
    check = AudioStreamCheck(FS, 1, restart_after=2.0)
    ok = np.zeros(1024, dtype=np.float32)
    check.check(stamp(0), FS, 1, 0, ok, arrival=100.0)
    check.check(stamp(0) + 10**18, FS, 1, 1024, ok, arrival=100.1)  # forged: 31 years ahead
    with pytest.raises(BadAudio, match="out of order"):
        check.check(stamp(2048), FS, 1, 2048, ok, arrival=102.0)  # 1.9 s after the forged one
    resumed = check.check(stamp(3072), FS, 1, 3072, ok, arrival=102.2)
    assert resumed.restarted and resumed.gap == 0 and "stamps went back after 2.1 s" in resumed.reason
    assert check.check(stamp(4096), FS, 1, 4096, ok, arrival=102.3).gap == 0
    # Without arrival times an earlier stamp stays out of order whatever the silence.
    plain = AudioStreamCheck(FS, 1)
    plain.check(stamp(0) + 10**18, FS, 1, 0, ok)
    with pytest.raises(BadAudio, match="out of order"):
        plain.check(stamp(1024), FS, 1, 1024, ok)


@pytest.mark.parametrize(
    ("rate", "channels", "size", "reason"),
    [
        (0, 1, 1500, "sample_rate 0 Hz; expected 44100"),
        (FS, 65535, 1500, "channels 65535; expected 1"),
        (FS, 2, 1501, "channels 2; expected 1"),
    ],
)
def test_the_malformed_sim_chunks_of_the_issue_are_refused(rate, channels, size, reason):
    """The chunks that killed mic_capture's sim source, checked as it now checks them (1 channel expected)."""
    with pytest.raises(BadAudio, match=reason):
        AudioStreamCheck(FS, 1).check(T0, rate, channels, 0, np.zeros(size, dtype=np.float32))
    with pytest.raises(BadAudio, match="not whole frames of 2 channels"):
        AudioStreamCheck(FS, 0).check(T0, FS, 2, 0, np.zeros(1501, dtype=np.float32))


def test_a_checked_chunk_keeps_every_channel_in_frames():
    data = np.arange(12, dtype=np.float32)  # 4 frames of 3 channels, interleaved
    chunk = AudioStreamCheck(FS, 3).check(T0, FS, 3, 0, data)
    np.testing.assert_array_equal(chunk.frames, data.reshape(4, 3))
    np.testing.assert_array_equal(chunk.samples, [0.0, 3.0, 6.0, 9.0])


def test_a_rechunker_told_of_a_restart_counts_no_dropped_frames():
    rechunker = Rechunker(1024)
    block = lambda index, frames: AudioBlock(np.ones((frames, 1), np.float32), FS, index, stamp(index))  # noqa: E731
    assert rechunker.push(block(0, 1500))[0].frames == 1024
    chunks = rechunker.push(block(10**15, 1024), restarted=True)
    assert [(c.first_sample_index, c.frames) for c in chunks] == [(1024, 476), (10**15, 1024)]
    assert rechunker.restarts == 1 and rechunker.dropped_frames == 0
    rechunker.push(block(10**15 + 1024 + 300, 1024))  # an ordinary dropout is still counted
    assert rechunker.dropped_frames == 300


# Kept audio -------------------------------------------------------------------------------------
def test_recent_audio_of_huge_chunks_is_bounded_in_frames_and_bytes():
    """The issue's 450 chunks of 10^5 samples: 9 s are kept (1.6 MB), the newest, exactly."""
    recent = RecentAudio(FS, 9.0)
    rng = np.random.default_rng(14)
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        last = []
        for k in range(450):
            samples = rng.uniform(-1, 1, 10**5).astype(np.float32)
            recent.append(k * 10**5, stamp(k * 10**5), samples)
            last = (last + [samples])[-5:]
            del samples
        grown = tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()
    assert recent.frames == recent.max_frames == 9 * FS and recent.seconds == 9.0
    kept_bytes = 9 * FS * 4
    last_bytes = 5 * 10**5 * 4  # the test's own copies of the last chunks
    assert grown < kept_bytes + last_bytes + 1_000_000, f"{grown / 1e6:.1f} MB held"
    chunks = list(recent)
    assert all(c.samples.base is None for c in chunks)  # no view holding a whole chunk
    indices = [c.first_sample_index for c in chunks]
    assert indices[0] == 450 * 10**5 - 9 * FS and np.all(np.diff(indices) > 0)
    assert abs(chunks[0].stamp_ns - stamp(indices[0])) <= 1  # the cut oldest chunk: index and stamp moved (to 1 ns)
    np.testing.assert_array_equal(np.concatenate([c.samples for c in chunks]), np.concatenate(last)[-9 * FS :])


def test_one_chunk_longer_than_the_bound_is_cut_to_its_newest_frames():
    recent = RecentAudio(FS, 1.0)
    samples = np.arange(3 * FS, dtype=np.float32)
    recent.append(500, stamp(500), samples, gap=7)
    (kept,) = list(recent)
    assert (kept.first_sample_index, kept.stamp_ns, kept.gap) == (500 + 2 * FS, stamp(500 + 2 * FS), 7)
    np.testing.assert_array_equal(kept.samples, samples[2 * FS :])
    assert recent.ending_from(stamp(3 * FS + 500)) == [kept] and recent.ending_from(stamp(3 * FS + 501)) == []
    recent.clear()
    assert recent.frames == 0 and len(recent) == 0


# Trajectories -----------------------------------------------------------------------------------
def joint_speed(q, qd):
    return np.abs(qd[:, 0])


@pytest.mark.parametrize(
    ("times", "reason"),
    [
        ([0.0], "lasts 0 ms, less than one 2 ms bin: nothing to hear"),
        ([0.0, 0.001], "lasts 1 ms, less than one 2 ms bin"),
        ([0.0, 30.5], "lasts 30.5 s; executions of at most 30 s are listened to"),
    ],
)
def test_an_execution_with_nothing_to_hear_or_too_long_is_refused(times, reason):
    executed = JointTrajectoryData(JOINTS, np.array(times), np.zeros((len(times), 6)))
    with pytest.raises(TrajectoryRejected, match=reason):
        listening_bins(executed, joint_speed, 0.002, 30.0)


def test_the_listening_bins_end_before_the_motion_and_the_peak_is_the_planned_one():
    """A rest-to-rest minimum-jerk move peaks at half its duration (closed form)."""
    move = minimum_jerk(JOINTS, np.zeros(6), np.full(6, 0.5), 1.0, 50).with_start_state(np.zeros(6))
    times, until = listening_bins(move, joint_speed, 0.002, 30.0)
    np.testing.assert_allclose(times, np.arange(500) * 0.002)
    assert until == pytest.approx(0.5, abs=1e-12)
    still = JointTrajectoryData(JOINTS, np.array([0.0, 0.2]), np.zeros((2, 6)))  # no motion: never a peak after 0
    assert listening_bins(still, joint_speed, 0.002, 30.0)[1] == 0.0


# Recording folder -------------------------------------------------------------------------------
@pytest.fixture
def root(tmp_path):
    root = tmp_path / "recordings"
    (root / "session").mkdir(parents=True)
    (tmp_path / "elsewhere").mkdir()
    os.symlink(tmp_path / "elsewhere", root / "out")
    os.symlink(root / "session", root / "in")
    return root


@pytest.mark.parametrize(
    "value", ["/", "../../x", "~root/x", "out", "out/deeper", "session/../../elsewhere", "out/../session", "/tmp"]
)
def test_a_recording_folder_outside_the_root_is_refused(root, value):
    with pytest.raises(ValueError, match="outside the recordings root"):
        folder_under(root, value)


def test_a_recording_folder_under_the_root_is_given_resolved(root):
    assert folder_under(root, "") == root
    assert folder_under(root, str(root)) == root
    assert folder_under(root, "session") == root / "session"
    assert folder_under(root, "new/deeper") == root / "new" / "deeper"  # need not exist yet
    assert folder_under(root, "in") == root / "session"  # a link that stays inside
    assert folder_under(root.parent / "recordings" / "session" / "..", "session") == root / "session"
