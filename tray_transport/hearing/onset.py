"""Hearing the slide offline: binned spectrograms, noise references and the slip onset.

The paper's pipeline for one trajectory setting: object-free trials are the noise, object
trials the signal; a binned spectrogram (after Clarke et al. 2018) with 100 Hz frequency bins
and time bins of one controller step; the first significant rise gives t_sliding, and the
planned trajectory at t_sliding gives v_sliding, a_sliding and alpha = |a| / (mu_s g).

Two ways to let the object-free trials in (noisereduce 3.x ignores y_noise in its
non-stationary mode, so the paper's wording cannot be taken literally):
- 'profile': a per-(time, frequency) noise profile of our own — the mean and spread of the
  object-free trials' binned spectrograms, aligned to the motion start — and a z-score of
  each object trial against it. The arm's vibration is non-stationary (it follows the
  speed), and the profile follows it bin by bin.
- 'stationary': noisereduce's stationary spectral gating with the object-free trials
  concatenated in 1-D as y_noise, then the binned spectrogram z-scored against the
  object-free trials processed the same way.

Times are seconds from the motion start; audio is int16 or float, mono.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from typing import Callable, Sequence

import numpy as np
from scipy import signal

from tray_transport.trajectory import JointTrajectoryData, TrajectoryRejected, sample

FREQUENCY_BIN = 100.0  # Hz
SLIDING_BAND = (2000.0, 12000.0)  # Hz: where sliding friction is heard over the arm


@dataclasses.dataclass
class BinnedSpectrogram:
    times: np.ndarray  # (T,) s, bin centres (controller steps)
    frequencies: np.ndarray  # (F,) Hz, bin centres
    log_magnitude: np.ndarray  # (T, F) log(1 + |X|) of magnitudes summed into 100 Hz bins

    def band(self, low: float, high: float) -> np.ndarray:
        return (self.frequencies >= low) & (self.frequencies <= high)


def _as_float(audio: np.ndarray) -> np.ndarray:
    audio = np.asarray(audio)
    return audio.astype(float) / 32768.0 if audio.dtype == np.int16 else audio.astype(float)


def binned_spectrogram(
    audio: np.ndarray,
    sample_rate: int,
    audio_start: float,
    bin_times: np.ndarray,
    frequency_bin: float = FREQUENCY_BIN,
    look_ahead: float = 0.002,
) -> BinnedSpectrogram:
    """Magnitude spectra of Hann windows n_fft = sample_rate / frequency_bin long (441 at 44.1 kHz)
    ending `look_ahead` s after each bin time (one 2 ms controller step: what an online
    detector can have heard by the end of the bin). Times in s from the motion start;
    audio[0] is at `audio_start`. Frames are placed by timestamp, since a 2 ms bin is a
    fractional number of samples (88.2)."""
    x = _as_float(audio)
    n_fft = int(round(sample_rate / frequency_bin))
    padded = np.concatenate([np.zeros(n_fft), x])
    ends = np.round((np.asarray(bin_times) + look_ahead - audio_start) * sample_rate).astype(int)
    # padded[end : end + n_fft] is x[end - n_fft : end], zeros before the audio starts.
    windows = np.lib.stride_tricks.sliding_window_view(padded, n_fft)[np.clip(ends, 0, len(x))]
    spectrum = np.abs(np.fft.rfft(windows * signal.get_window("hann", n_fft), axis=1))
    frequencies = np.fft.rfftfreq(n_fft, 1.0 / sample_rate)
    return BinnedSpectrogram(np.asarray(bin_times, dtype=float), frequencies, np.log1p(spectrum))


@dataclasses.dataclass
class NoiseProfile:
    """Mean and spread of object-free binned spectrograms, per (time, frequency) bin."""

    mean: np.ndarray  # (T, F)
    spread: np.ndarray  # (T, F), floored

    @classmethod
    def from_spectrograms(cls, spectrograms: Sequence[BinnedSpectrogram], floor: float = 1e-3) -> "NoiseProfile":
        stack = np.stack([s.log_magnitude for s in spectrograms])
        spread = stack.std(axis=0, ddof=1) if len(stack) > 1 else np.zeros(stack.shape[1:])
        # The spread of a few trials is noisy: never below the median spread of its frequency.
        spread = np.maximum(spread, np.median(spread, axis=0, keepdims=True))
        return cls(stack.mean(axis=0), np.maximum(spread, floor))

    def zscore(self, spectrogram: BinnedSpectrogram) -> np.ndarray:
        return (spectrogram.log_magnitude - self.mean) / self.spread


def band_score(z: np.ndarray, spectrogram: BinnedSpectrogram, band=SLIDING_BAND) -> np.ndarray:
    """Per time bin: the mean z-score over the sliding band."""
    return z[:, spectrogram.band(*band)].mean(axis=1)


def first_rise(score: np.ndarray, times: np.ndarray, threshold: float, until: float, persistence: int = 2) -> float | None:
    """The first time (s) where the score exceeds the threshold for `persistence` bins, before `until`."""
    above = (score > threshold) & (times <= until)
    for i in range(len(above) - persistence + 1):
        if above[i : i + persistence].all():
            return float(times[i])
    return None


def trial_spectrogram(
    method: str, audio: np.ndarray, audio_start: float, sample_rate: int, bin_times: np.ndarray, noise_audio=None
) -> BinnedSpectrogram:
    """The binned spectrogram of a trial as a method sees it ('stationary': after noisereduce)."""
    x = _as_float(audio)
    if method == "stationary":
        import noisereduce

        x = noisereduce.reduce_noise(y=x, sr=sample_rate, y_noise=noise_audio, stationary=True)
    return binned_spectrogram(x, sample_rate, audio_start, bin_times)


@dataclasses.dataclass
class OnsetDetector:
    """One trajectory setting: noise reference, threshold calibrated on held-out object-free trials."""

    method: str  # 'profile' or 'stationary'
    bin_times: np.ndarray  # s from the motion start
    sample_rate: int
    profile: NoiseProfile
    threshold: float
    noise_audio: np.ndarray | None = None  # 'stationary': the concatenated object-free trials

    @classmethod
    def calibrate(
        cls,
        method: str,
        noise_trials: Sequence[tuple[np.ndarray, float]],
        held_out: Sequence[tuple[np.ndarray, float]],
        sample_rate: int,
        bin_times: np.ndarray,
        until: float,
        margin: float = 1.0,
    ) -> "OnsetDetector":
        """noise_trials, held_out: (audio, audio_start) pairs of object-free executions.

        The threshold is the held-out trials' largest band score before `until`, plus `margin`.
        """
        if method not in ("profile", "stationary"):
            raise ValueError(f"unknown noise method '{method}': use 'profile' or 'stationary'")
        bin_times = np.asarray(bin_times, dtype=float)
        noise_audio = np.concatenate([_as_float(a) for a, _ in noise_trials]) if method == "stationary" else None
        profile = NoiseProfile.from_spectrograms(
            [trial_spectrogram(method, a, s, sample_rate, bin_times, noise_audio) for a, s in noise_trials]
        )
        detector = cls(method, bin_times, sample_rate, profile, 0.0, noise_audio)
        mask = bin_times <= until
        detector.threshold = max(float(detector.score(a, s)[mask].max()) for a, s in held_out) + margin
        return detector

    def score(self, audio: np.ndarray, audio_start: float) -> np.ndarray:
        """Per bin: the mean z-score over the sliding band against the noise profile."""
        spectrogram = trial_spectrogram(self.method, audio, audio_start, self.sample_rate, self.bin_times, self.noise_audio)
        return band_score(self.profile.zscore(spectrogram), spectrogram)

    def onset(self, audio: np.ndarray, audio_start: float, until: float) -> float | None:
        """t_sliding (s from motion start), or None if nothing rises before `until`."""
        return first_rise(self.score(audio, audio_start), self.bin_times, self.threshold, until)


@dataclasses.dataclass
class SlidingFeatures:
    time: float  # s from the motion start
    velocity: np.ndarray  # planned tray velocity at t_sliding, base frame, m/s
    acceleration: np.ndarray  # planned tray acceleration at t_sliding, base frame, m/s^2
    alpha: float  # |a| / (mu_s g)


def sliding_features(profile, t_sliding: float, mu_s: float, gravity: float = 9.81) -> SlidingFeatures:
    """v_sliding, a_sliding from the planned line profile at t_sliding, and alpha (the paper)."""
    velocity, acceleration = profile.at(t_sliding)
    return SlidingFeatures(t_sliding, velocity, acceleration, float(np.linalg.norm(acceleration) / (mu_s * gravity)))


def plot_onset(spectrogram: BinnedSpectrogram, profile, t_sliding: float | None, path, title: str = "") -> None:
    """A figure like the paper's Fig. 3: binned spectrogram, planned speed over it, t_sliding marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axis = plt.subplots(figsize=(8, 4.5), dpi=100)
    extent = (spectrogram.times[0], spectrogram.times[-1], spectrogram.frequencies[0] / 1e3, spectrogram.frequencies[-1] / 1e3)
    decibels = 20 * np.log10(np.expm1(spectrogram.log_magnitude) + 1e-9)
    image = axis.imshow(
        decibels.T, origin="lower", aspect="auto", extent=extent, cmap="magma", vmin=decibels.max() - 70, vmax=decibels.max()
    )
    axis.set_xlabel("time from motion start (s)")
    axis.set_ylabel("frequency (kHz)")
    figure.colorbar(image, ax=axis, pad=0.12, label="magnitude (dB)")
    speed_axis = axis.twinx()
    speed_axis.plot(profile.times, profile.speed(), color="cyan", linewidth=1.5, label="planned speed")
    speed_axis.set_ylabel("planned tray speed (m/s)")
    if t_sliding is not None:
        axis.axvline(t_sliding, color="lime", linestyle="--", linewidth=1.5)
        speed_axis.annotate(f"t_sliding = {t_sliding:.3f} s", (t_sliding, profile.speed().max() * 0.9), color="lime",
                            xytext=(5, 0), textcoords="offset points")
    axis.set_title(title or "binned spectrogram (100 Hz x 2 ms bins)")
    figure.tight_layout()
    figure.savefig(path)
    plt.close(figure)


class StreamingOnset:
    """The detector run causally on audio as it arrives (the online form of `OnsetDetector`).

    Feed chunks by their running sample index; each bin is scored as soon as the audio up to
    its window's end (one bin after its time) has arrived, exactly as the offline pipeline
    scores it, and the onset is reported once, at the first bin that stays above threshold
    for `persistence` bins. `motion_start_index` is the audio sample index of the motion start.
    """

    def __init__(self, detector: OnsetDetector, motion_start_index: int, until: float, persistence: int = 2,
                 look_ahead: float = 0.002):
        if detector.method != "profile":
            raise ValueError("the streaming detector uses the 'profile' noise method (noisereduce is not causal)")
        self.detector, self.until, self.persistence = detector, until, persistence
        fs = detector.sample_rate
        self.n_fft = int(round(fs / FREQUENCY_BIN))
        self._window = signal.get_window("hann", self.n_fft)
        self._ends = motion_start_index + np.round((detector.bin_times + look_ahead) * fs).astype(int)
        self._band = None
        self._buffer = np.zeros(0)
        self._buffer_start = motion_start_index - self.n_fft  # sample index of _buffer[0]
        self._next_bin = 0
        self._run = 0
        self.scores: list[float] = []
        self.onset: float | None = None

    def feed(self, first_sample_index: int, samples: np.ndarray) -> float | None:
        """Add a chunk (contiguous with the previous one); returns the onset when first found."""
        x = _as_float(samples)
        expected = self._buffer_start + len(self._buffer)
        if first_sample_index > expected:  # a gap: the missing samples count as silence
            x = np.concatenate([np.zeros(first_sample_index - expected), x])
        elif first_sample_index < expected:
            x = x[expected - first_sample_index :]
        self._buffer = np.concatenate([self._buffer, x])
        profile = self.detector.profile
        while self._next_bin < len(self._ends) and self.onset is None:
            end = self._ends[self._next_bin]
            if end > self._buffer_start + len(self._buffer):
                break  # not heard yet
            begin = end - self.n_fft
            frame = np.zeros(self.n_fft)
            lo = max(begin, self._buffer_start)
            if end > lo:
                frame[lo - begin :] = self._buffer[lo - self._buffer_start : end - self._buffer_start]
            magnitude = np.log1p(np.abs(np.fft.rfft(frame * self._window)))
            if self._band is None:
                frequencies = np.fft.rfftfreq(self.n_fft, 1.0 / self.detector.sample_rate)
                self._band = (frequencies >= SLIDING_BAND[0]) & (frequencies <= SLIDING_BAND[1])
            i = self._next_bin
            z = (magnitude - profile.mean[i]) / profile.spread[i]
            score = float(z[self._band].mean())
            self.scores.append(score)
            time_i = float(self.detector.bin_times[i])
            self._run = self._run + 1 if (score > self.detector.threshold and time_i <= self.until) else 0
            if self._run >= self.persistence:
                self.onset = float(self.detector.bin_times[i - self.persistence + 1])
            self._next_bin += 1
        # Keep only what the next window can still need.
        keep_from = (self._ends[self._next_bin] - self.n_fft) if self._next_bin < len(self._ends) else len(self._buffer)
        drop = max(0, min(len(self._buffer), keep_from - self._buffer_start))
        self._buffer, self._buffer_start = self._buffer[drop:], self._buffer_start + drop
        return self.onset


def check_listenable(duration: float, bin_s: float, max_duration_s: float) -> None:
    """TrajectoryRejected for a motion of `duration` s shorter than one bin (a single point at
    t = 0: nothing to hear) or longer than `max_duration_s` (its bins, noise profile and
    calibration audio grow with it)."""
    if not duration >= bin_s:
        raise TrajectoryRejected(f"the motion lasts {duration * 1e3:.3g} ms, less than one {bin_s * 1e3:g} ms bin: "
                                 "nothing to hear")
    if duration > max_duration_s:
        raise TrajectoryRejected(f"the motion lasts {duration:.6g} s; executions of at most {max_duration_s:g} s are "
                                 "listened to")


def listening_bins(executed: JointTrajectoryData, tray_speed: Callable[[np.ndarray, np.ndarray], float],
                   bin_s: float, max_duration_s: float) -> tuple[np.ndarray, float]:
    """The bins an execution is heard in and the time of its planned peak tray speed (onsets are looked for before it).

    executed: the trajectory as the controller runs it (from the start state, validated);
    tray_speed(q, qd): the tray's speed, m/s. Returns the bin times (s from the motion
    start, every `bin_s`) and the peak's time (s). Raises TrajectoryRejected as
    `check_listenable` does.
    """
    check_listenable(executed.duration, bin_s, max_duration_s)
    times = np.arange(0.0, executed.duration, bin_s)
    q, qd, _ = sample(executed, times)
    speeds = np.array([tray_speed(a, b) for a, b in zip(q, qd)])
    return times, float(times[int(np.argmax(speeds))])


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

    def __init__(self, sample_rate: int, channels: int = 0, max_gap_s: float = MAX_AUDIO_GAP_S,
                 restart_after: float = AUDIO_RESTART_AFTER_S):
        self.sample_rate, self.channels = int(sample_rate), int(channels)
        self.max_gap_frames = int(round(max_gap_s * self.sample_rate))
        self.restart_after = restart_after
        self._last_stamp_ns: int | None = None
        self._last_arrival = -math.inf
        self._last_first = 0
        self._next_index = 0  # first_sample_index the next contiguous chunk carries

    def check(self, stamp_ns: int, sample_rate: int, channels: int, first_sample_index: int, data,
              arrival: float | None = None) -> CheckedChunk:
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
                    f"first_sample_index {first_sample_index} repeats frames up to {self._next_index - 1} already received"
                )
            elif first_sample_index - self._next_index > self.max_gap_frames:
                restarted = True
                reason = (f"first_sample_index jumped {first_sample_index - self._next_index} frames ahead, "
                          f"over {self.max_gap_frames / self.sample_rate:g} s")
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
                oldest.samples[excess:].copy(), oldest.gap,
            )
            self.frames -= excess

    def ending_from(self, stamp_ns: int) -> list[KeptChunk]:
        """The chunks whose audio ends at or after `stamp_ns` (ns), oldest first."""
        return [c for c in self._chunks if c.stamp_ns + len(c.samples) * 1e9 / self.sample_rate >= stamp_ns]

    def clear(self) -> None:
        self._chunks.clear()
        self.frames = 0
