"""Checks on a live audio stream (AudioChunk fields as plain values), and the newest audio kept.

`AudioStreamCheck` refuses unusable chunks (BadAudio) and reports gaps and restarted captures;
`RecentAudio` keeps a bounded window of one stream. Frames are sample indices since the capture
started; stamps are ns.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque

import numpy as np


class BadAudio(ValueError):
    """An AudioChunk that cannot be used; the message names the field."""


# s: a forward jump of first_sample_index beyond this much audio is a restarted capture, not a dropout. A
# mic_capture_node killed and restarted costs seconds of the simulator's running index (3-5 s measured).
MAX_AUDIO_GAP_S = 60.0

MAX_SAMPLE_INDEX = 2**53  # frames: the end of a chunk's index range (6,400 years at 44.1 kHz); exact in float64

AUDIO_RESTART_AFTER_S = 2.0  # s without an accepted chunk after which an earlier stamp is a restarted capture


@dataclasses.dataclass
class CheckedChunk:
    frames: np.ndarray  # (frames, channels) float32, full scale
    gap: int  # frames missing between the previous chunk and this one (0: contiguous)
    restarted: bool  # a new capture began: the index went back, jumped ahead too far, or the stamps started again
    reason: str = ""  # why `restarted`, for the log

    @property
    def samples(self) -> np.ndarray:
        """The first channel, float64."""
        return self.frames[:, 0].astype(float)


class AudioStreamCheck:
    """Checks the AudioChunks of one stream in arrival order (fields as plain values).

    A chunk is refused (BadAudio) for another sample rate, channels < 1 or other than
    expected (`channels` 0: any), no samples, a length that is not whole frames, non-finite
    samples, frames past MAX_SAMPLE_INDEX, a stamp earlier than the last accepted chunk's, or
    samples already received. Accepted chunks report a gap in first_sample_index (a dropout
    of at most `max_gap_s` of audio) and a restarted capture: the index went back at a later
    stamp, or jumped ahead by more than `max_gap_s` (a dropout that long is not told apart
    from a new capture, and a forged index is not taken for frames lost), or, with arrival
    times given, a chunk stamped earlier than the last accepted one came more than
    `restart_after` s (monotonic) after it: a publisher that started again on an earlier
    clock, or a stream that a single chunk stamped in the future would otherwise stop.
    """

    def __init__(
        self,
        sample_rate: int,
        channels: int = 0,
        max_gap_s: float = MAX_AUDIO_GAP_S,
        restart_after: float = AUDIO_RESTART_AFTER_S,
    ):
        self.sample_rate, self.channels = int(sample_rate), int(channels)
        self.max_gap_frames = int(round(max_gap_s * self.sample_rate))
        self.restart_after = restart_after
        self._last_stamp_ns: int | None = None
        self._last_arrival = -math.inf
        self._last_first = 0
        self._next_index = 0  # first_sample_index the next contiguous chunk carries

    def check(
        self,
        stamp_ns: int,
        sample_rate: int,
        channels: int,
        first_sample_index: int,
        data,
        arrival: float | None = None,
    ) -> CheckedChunk:
        """The chunk's frames, its gap and whether a new capture began; `arrival`: s, monotonic."""
        if sample_rate != self.sample_rate:
            raise BadAudio(f"sample_rate {sample_rate} Hz; expected {self.sample_rate} Hz")
        if channels < 1 or (self.channels and channels != self.channels):
            expected = f"{self.channels}" if self.channels else ">= 1"
            raise BadAudio(f"channels {channels}; expected {expected}")
        data = np.asarray(data, dtype=np.float32)
        if data.size == 0:
            raise BadAudio("empty chunk: data has no samples")
        if data.size % channels:
            raise BadAudio(f"data has {data.size} samples, not whole frames of {channels} channels")
        bad = int(np.count_nonzero(~np.isfinite(data)))
        if bad:
            raise BadAudio(f"data has {bad} non-finite samples (NaN or inf)")
        frames = data.size // channels
        if not 0 <= first_sample_index <= MAX_SAMPLE_INDEX - frames:
            raise BadAudio(f"first_sample_index {first_sample_index}: its {frames} frames run past {MAX_SAMPLE_INDEX}")
        gap, restarted, reason = 0, False, ""
        if self._last_stamp_ns is not None:
            if stamp_ns < self._last_stamp_ns:
                if arrival is None or arrival - self._last_arrival <= self.restart_after:
                    raise BadAudio(
                        f"header.stamp {(self._last_stamp_ns - stamp_ns) * 1e-6:.3f} ms before the previous chunk's: "
                        "out of order"
                    )
                restarted, reason = True, f"stamps went back after {arrival - self._last_arrival:.1f} s without audio"
            elif first_sample_index < self._last_first and stamp_ns > self._last_stamp_ns:
                restarted, reason = True, "first_sample_index went back"
            elif first_sample_index < self._next_index:
                raise BadAudio(
                    f"first_sample_index {first_sample_index} repeats frames up to {self._next_index - 1} "
                    "already received"
                )
            elif first_sample_index - self._next_index > self.max_gap_frames:
                restarted = True
                reason = (
                    f"first_sample_index jumped {first_sample_index - self._next_index} frames ahead, "
                    f"over {self.max_gap_frames / self.sample_rate:g} s"
                )
            else:
                gap = first_sample_index - self._next_index
        self._last_stamp_ns, self._last_first = stamp_ns, first_sample_index
        if arrival is not None:
            self._last_arrival = arrival
        self._next_index = first_sample_index + frames
        return CheckedChunk(data.reshape(frames, channels), gap, restarted, reason)


@dataclasses.dataclass(frozen=True)
class KeptChunk:
    first_sample_index: int  # frames since capture start
    stamp_ns: int  # capture time of its first frame, ns
    samples: np.ndarray  # (frames,) float32, one channel
    gap: int  # frames missing before it in the stream


class RecentAudio:
    """The newest `seconds` of one audio stream (one channel), bounded in frames whatever the chunk sizes.

    At most round(seconds * sample_rate) frames are kept (4 bytes each): the oldest chunks
    are let go, and the oldest one left is cut to its newest frames (index and stamp moved
    with it), so that one long chunk cannot hold more either.
    """

    def __init__(self, sample_rate: int, seconds: float):
        if not (sample_rate > 0 and seconds > 0):
            raise ValueError(f"sample_rate and seconds must be > 0, got {sample_rate} and {seconds}")
        self.sample_rate = int(sample_rate)
        self.max_frames = max(1, int(round(seconds * self.sample_rate)))
        self._chunks: deque[KeptChunk] = deque()
        self.frames = 0

    @property
    def seconds(self) -> float:
        """The audio kept, s."""
        return self.frames / self.sample_rate

    def __len__(self) -> int:
        return len(self._chunks)

    def __iter__(self):
        return iter(self._chunks)

    def append(self, first_sample_index: int, stamp_ns: int, samples, gap: int = 0) -> None:
        """Keep a chunk (a copy of it, float32), letting go of the oldest audio beyond the bound."""
        kept = KeptChunk(first_sample_index, stamp_ns, np.array(samples, dtype=np.float32), gap)
        self._chunks.append(kept)
        self.frames += len(kept.samples)
        while self.frames > self.max_frames:
            oldest, excess = self._chunks[0], self.frames - self.max_frames
            if len(oldest.samples) <= excess:
                self._chunks.popleft()
                self.frames -= len(oldest.samples)
                continue
            # A copy: a view would hold the whole chunk's memory.
            self._chunks[0] = KeptChunk(
                oldest.first_sample_index + excess,
                oldest.stamp_ns + (excess * 1_000_000_000 + self.sample_rate // 2) // self.sample_rate,
                oldest.samples[excess:].copy(),
                oldest.gap,
            )
            self.frames -= excess

    def ending_from(self, stamp_ns: int) -> list[KeptChunk]:
        """The chunks whose audio ends at or after `stamp_ns` (ns), oldest first."""
        return [c for c in self._chunks if c.stamp_ns + len(c.samples) * 1e9 / self.sample_rate >= stamp_ns]

    def clear(self) -> None:
        self._chunks.clear()
        self.frames = 0
