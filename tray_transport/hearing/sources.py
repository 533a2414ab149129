"""Contact-microphone audio as blocks of frames stamped on the ROS clock (no rclpy here).

Three sources feed mic_capture_node, all giving `AudioBlock`s (float32 frames, interleaved
channels as columns, the index of the first frame counted from capture start and the ROS
time of its capture):

- `DeviceSource`: a sound device through PortAudio (sounddevice). Each block's capture time
  is PortAudio's `inputBufferAdcTime`, on the stream's time base (`stream.time`, here
  CLOCK_REALTIME), mapped to the ROS clock by an offset measured as the midpoint of two ROS
  clock reads around `stream.time` (the tightest of a few tries, re-measured on request so
  that a drifting or simulated ROS clock is followed). The ADC times are then smoothed by a
  slewed clock: the target offset of the line ADC(i) = offset + i/rate is the interquartile
  mean, over the last `smoothing_s`, of (ADC time - first index/rate) of the blocks; the
  stamps' offset moves towards it by at most `max_slew` (s per s of audio), so consecutive
  stamps are frames/rate apart to within max_slew * frames/rate (0.12 ms at 1024 frames), as
  a real ADC's are, and the stamps still follow drift and lasting shifts (5 ms per s).
  Measured with PulseAudio's null-sink monitor through ALSA: an idle sink's ADC times lie
  within 0.03 ms of a line; while a stream plays into the sink they scatter and shift by up
  to a block (23 ms at 1024 frames), the monitor being delivered in bursts.
  Input overflows (PortAudio's flag) are counted; the frames an overflow lost are estimated
  from the ADC time's jump beyond the line and skipped in the index, so the gap shows.
- `FileSource`: a WAV/FLAC file (soundfile) replayed at real speed: a block is released once
  the clock has passed the capture time of its last frame; optionally looped, indices
  continuing without a gap.
- `Rechunker`: re-cuts a stream that arrives in blocks of another size (the simulator's
  /mock/contact_mic) into chunks of the configured size, keeping the indices and stamping
  each chunk from the block that holds its first frame. A jump forward in the indices is
  counted as dropped frames and ends the current chunk early (a short chunk), so no chunk
  spans a gap; a block that begins a new capture (as its caller's AudioStreamCheck tells)
  ends it too and counts as a restart.
"""

from __future__ import annotations

import dataclasses
import queue
import threading
from collections import deque
from collections.abc import Callable
from pathlib import Path

import numpy as np
import soundfile
from scipy.stats import trim_mean

CHUNK_FRAMES_MIN, CHUNK_FRAMES_MAX = 512, 2048


@dataclasses.dataclass(frozen=True)
class AudioBlock:
    """Consecutive frames of one stream.

    samples: float32, shape (frames, channels), full scale [-1, 1].
    first_sample_index: index of the first frame since capture start (frames).
    stamp_ns: ROS time of the first frame's capture, ns.
    """

    samples: np.ndarray
    sample_rate: int
    first_sample_index: int
    stamp_ns: int

    @property
    def frames(self) -> int:
        return self.samples.shape[0]

    @property
    def channels(self) -> int:
        return self.samples.shape[1]


def check_chunk_frames(chunk_frames: int) -> int:
    """The chunk size if it is in [512, 2048] frames; raises ValueError otherwise."""
    if not CHUNK_FRAMES_MIN <= chunk_frames <= CHUNK_FRAMES_MAX:
        raise ValueError(f"chunk_frames must be in [{CHUNK_FRAMES_MIN}, {CHUNK_FRAMES_MAX}] frames, got {chunk_frames}")
    return chunk_frames


def frames_to_ns(frames: int, sample_rate: int) -> int:
    """Duration of `frames` at `sample_rate` Hz, in ns (rounded)."""
    return (frames * 1_000_000_000 + sample_rate // 2) // sample_rate


class Rechunker:
    """Cuts blocks of any size into chunks of `chunk_frames`, keeping indices and first-frame stamps."""

    def __init__(self, chunk_frames: int):
        self.chunk_frames = check_chunk_frames(chunk_frames)
        self.dropped_frames = 0  # frames missing between blocks (forward jumps of the index)
        self.restarts = 0  # backward jumps or format changes: the stream started again
        self._pending: list[AudioBlock] = []  # blocks (or their tails) not yet cut into chunks
        self._next_index: int | None = None

    def push(self, block: AudioBlock, restarted: bool = False) -> list[AudioBlock]:
        """The chunks completed by `block` (a short chunk first where the stream jumped).

        restarted: the block begins a new capture whatever its index (as AudioStreamCheck
        tells): counted as a restart, not as frames dropped.
        """
        chunks = []
        if self._next_index is not None:
            head = self._pending[0] if self._pending else None
            same_format = head is None or (head.sample_rate, head.channels) == (block.sample_rate, block.channels)
            if block.first_sample_index != self._next_index or not same_format or restarted:
                if block.first_sample_index > self._next_index and same_format and not restarted:
                    self.dropped_frames += block.first_sample_index - self._next_index
                else:
                    self.restarts += 1
                if self._pending:
                    chunks.append(self._cut(sum(b.frames for b in self._pending)))
        self._pending.append(block)
        self._next_index = block.first_sample_index + block.frames
        while sum(b.frames for b in self._pending) >= self.chunk_frames:
            chunks.append(self._cut(self.chunk_frames))
        return chunks

    def _cut(self, frames: int) -> AudioBlock:
        first = self._pending[0]
        pieces, taken = [], 0
        while taken < frames:
            block = self._pending.pop(0)
            take = min(block.frames, frames - taken)
            pieces.append(block.samples[:take])
            if take < block.frames:
                self._pending.insert(
                    0,
                    AudioBlock(
                        block.samples[take:],
                        block.sample_rate,
                        block.first_sample_index + take,
                        block.stamp_ns + frames_to_ns(take, block.sample_rate),
                    ),
                )
            taken += take
        return AudioBlock(np.concatenate(pieces), first.sample_rate, first.first_sample_index, first.stamp_ns)


class FileSource:
    """A WAV/FLAC file replayed at real speed from `start_ns` (ROS time, ns) on, in blocks of
    `chunk_frames`; with start_ns None the replay starts at the first take()."""

    def __init__(self, path: str | Path, chunk_frames: int, start_ns: int | None = None, loop: bool = False):
        self.chunk_frames = check_chunk_frames(chunk_frames)
        try:
            self._file = soundfile.SoundFile(str(path))
        except (soundfile.LibsndfileError, RuntimeError, OSError) as error:
            raise ValueError(f"cannot read audio file {path!r}: {error}") from error
        if self._file.frames == 0:
            raise ValueError(f"audio file {path!r} holds no frames")
        self.sample_rate = self._file.samplerate
        self.channels = self._file.channels
        self.loop = loop
        self.start_ns = start_ns
        self._next_index = 0
        self.finished = False

    def take(self, now_ns: int) -> list[AudioBlock]:
        """The blocks whose last frame was 'captured' by `now_ns` (ROS time)."""
        if self.start_ns is None:
            self.start_ns = now_ns
        blocks = []
        while not self.finished and self._due_ns(self._next_index + self.chunk_frames) <= now_ns:
            samples = self._read(self.chunk_frames)
            if samples.shape[0] == 0:
                break
            blocks.append(AudioBlock(samples, self.sample_rate, self._next_index, self._due_ns(self._next_index)))
            self._next_index += samples.shape[0]
        return blocks

    @property
    def frames_released(self) -> int:
        return self._next_index

    def _due_ns(self, index: int) -> int:
        return self.start_ns + frames_to_ns(index, self.sample_rate)

    def _read(self, frames: int) -> np.ndarray:
        pieces, count = [], 0
        while count < frames:
            piece = self._file.read(frames - count, dtype="float32", always_2d=True)
            pieces.append(piece)
            count += piece.shape[0]
            if count < frames:
                if not self.loop:
                    self.finished = True
                    break
                self._file.seek(0)
        return np.concatenate(pieces)

    def close(self) -> None:
        self._file.close()


class DeviceSource:
    """A PortAudio input device; blocks are queued from PortAudio's thread and taken with `take()`.

    device: a name (or unique part of it, e.g. "pulse") or an index; None: PortAudio's default input.
    ros_now_ns: reads the ROS clock (ns). on_block: called from PortAudio's thread after each
    queued block (e.g. to wake an executor). smoothing_s: window of the ADC times' robust mean;
    max_slew: the most the stamps' offset moves, s per s of audio.
    """

    def __init__(
        self,
        device: str | int | None,
        sample_rate: int,
        channels: int,
        chunk_frames: int,
        ros_now_ns: Callable[[], int],
        on_block: Callable[[], None] = lambda: None,
        smoothing_s: float = 5.0,
        max_slew: float = 0.005,
    ):
        import sounddevice  # loads PortAudio; only this source needs it

        self.chunk_frames = check_chunk_frames(chunk_frames)
        if channels < 1:
            raise ValueError(f"channels must be >= 1, got {channels}")
        try:
            info = sounddevice.query_devices(device, "input")
            sounddevice.check_input_settings(device, channels=channels, dtype="float32", samplerate=sample_rate)
        except (ValueError, sounddevice.PortAudioError) as error:
            inputs = [
                f"{i}: {d['name']}" for i, d in enumerate(sounddevice.query_devices()) if d["max_input_channels"] > 0
            ]
            raise ValueError(
                f"sound device {device!r} cannot capture {channels} channel(s) at {sample_rate} Hz "
                f"({error}); input devices: {inputs or 'none'}"
            ) from error
        self.device_name = info["name"]
        self.sample_rate = sample_rate
        self._ros_now_ns = ros_now_ns
        self._on_block = on_block
        self._queue: queue.SimpleQueue[AudioBlock] = queue.SimpleQueue()
        self._lock = threading.Lock()  # counters and clock model, shared with PortAudio's thread
        self._offsets = deque(maxlen=max(1, int(smoothing_s * sample_rate / chunk_frames)))
        self._max_slew = max_slew
        self._stamp_offset_ns: int | None = None  # stamp of frame i = this + i/rate; None: not yet set
        self._next_index = 0
        self.overruns = 0  # callbacks that reported an input overflow
        self.dropped_frames = 0  # frames the overflows lost, estimated from the ADC times
        self.clock_offset_ns = 0  # ROS time - stream time
        self.clock_offset_uncertainty_ns = 0
        self._stream = sounddevice.InputStream(
            device=device,
            samplerate=sample_rate,
            channels=channels,
            blocksize=chunk_frames,
            dtype="float32",
            callback=self._callback,
        )
        self.sync_clock()

    def start(self) -> None:
        self._stream.start()

    def stop(self) -> None:
        """Stop capturing at once (abort: what PortAudio still buffers is not wanted)."""
        self._stream.abort()
        self._stream.close()

    def sync_clock(self, tries: int = 5) -> None:
        """Measure ROS time - stream time: the midpoint of two ROS reads around stream.time, the tightest try."""
        best = None
        for _ in range(tries):
            before = self._ros_now_ns()
            stream_ns = round(self._stream.time * 1e9)
            after = self._ros_now_ns()
            if best is None or after - before < best[1]:
                best = ((before + after) // 2 - stream_ns, after - before)
        with self._lock:
            self.clock_offset_ns, self.clock_offset_uncertainty_ns = best[0], best[1] // 2

    def take(self) -> list[AudioBlock]:
        """The blocks captured since the last call, oldest first."""
        blocks = []
        while True:
            try:
                blocks.append(self._queue.get_nowait())
            except queue.Empty:
                return blocks

    def _robust_offset(self) -> int:
        """Interquartile mean of the blocks' (ADC time - index/rate), ns (relative to one of them: float64
        cannot hold ns since 1970)."""
        reference = self._offsets[0]
        return reference + round(float(trim_mean(np.array(self._offsets, dtype=np.int64) - reference, 0.25)))

    def _callback(self, indata: np.ndarray, frames: int, time_info, status) -> None:
        # PortAudio reports 0 where the host API knows no ADC time; then the block ended by now.
        adc_s = time_info.inputBufferAdcTime or time_info.currentTime - frames / self.sample_rate
        with self._lock:
            adc_ns = round(adc_s * 1e9) + self.clock_offset_ns
            if status.input_overflow:
                self.overruns += 1
                if self._stamp_offset_ns is not None:
                    expected_ns = self._stamp_offset_ns + frames_to_ns(self._next_index, self.sample_rate)
                    lost = max(0, round((adc_ns - expected_ns) * self.sample_rate / 1e9))
                    self._next_index += lost
                    self.dropped_frames += lost
                self._offsets.clear()  # the line starts again after a gap
                self._stamp_offset_ns = None
            index = self._next_index
            self._offsets.append(adc_ns - frames_to_ns(index, self.sample_rate))
            target_ns = self._robust_offset()
            if self._stamp_offset_ns is None:
                self._stamp_offset_ns = target_ns
            else:
                limit = round(self._max_slew * frames_to_ns(frames, self.sample_rate))
                self._stamp_offset_ns += min(limit, max(-limit, target_ns - self._stamp_offset_ns))
            stamp_ns = self._stamp_offset_ns + frames_to_ns(index, self.sample_rate)
            self._next_index += frames
        self._queue.put(AudioBlock(indata.copy(), self.sample_rate, index, stamp_ns))
        self._on_block()
