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
from collections.abc import Callable, Sequence

import numpy as np
from scipy import signal

from tray_transport.hearing.spectrogram import (
    FREQUENCY_BIN,
    SLIDING_BAND,
    BinnedSpectrogram,
    as_float,
    trial_spectrogram,
)
from tray_transport.model.trajectory import JointTrajectoryData, TrajectoryRejected, sample


@dataclasses.dataclass
class NoiseProfile:
    """Mean and spread of object-free binned spectrograms, per (time, frequency) bin."""

    mean: np.ndarray  # (T, F)
    spread: np.ndarray  # (T, F), floored

    @classmethod
    def from_spectrograms(cls, spectrograms: Sequence[BinnedSpectrogram], floor: float = 1e-3) -> NoiseProfile:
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


def first_rise(
    score: np.ndarray, times: np.ndarray, threshold: float, until: float, persistence: int = 2
) -> float | None:
    """The first time (s) where the score exceeds the threshold for `persistence` bins, before `until`."""
    above = (score > threshold) & (times <= until)
    for i in range(len(above) - persistence + 1):
        if above[i : i + persistence].all():
            return float(times[i])
    return None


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
    ) -> OnsetDetector:
        """noise_trials, held_out: (audio, audio_start) pairs of object-free executions.

        The threshold is the held-out trials' largest band score before `until`, plus `margin`.
        """
        if method not in ("profile", "stationary"):
            raise ValueError(f"unknown noise method '{method}': use 'profile' or 'stationary'")
        bin_times = np.asarray(bin_times, dtype=float)
        noise_audio = np.concatenate([as_float(a) for a, _ in noise_trials]) if method == "stationary" else None
        profile = NoiseProfile.from_spectrograms(
            [trial_spectrogram(method, a, s, sample_rate, bin_times, noise_audio) for a, s in noise_trials]
        )
        detector = cls(method, bin_times, sample_rate, profile, 0.0, noise_audio)
        mask = bin_times <= until
        detector.threshold = max(float(detector.score(a, s)[mask].max()) for a, s in held_out) + margin
        return detector

    def score(self, audio: np.ndarray, audio_start: float) -> np.ndarray:
        """Per bin: the mean z-score over the sliding band against the noise profile."""
        spectrogram = trial_spectrogram(
            self.method, audio, audio_start, self.sample_rate, self.bin_times, self.noise_audio
        )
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


class StreamingOnset:
    """The detector run causally on audio as it arrives (the online form of `OnsetDetector`).

    Feed chunks by their running sample index; each bin is scored as soon as the audio up to
    its window's end (one bin after its time) has arrived, exactly as the offline pipeline
    scores it, and the onset is reported once, at the first bin that stays above threshold
    for `persistence` bins. `motion_start_index` is the audio sample index of the motion start.
    """

    def __init__(
        self,
        detector: OnsetDetector,
        motion_start_index: int,
        until: float,
        persistence: int = 2,
        look_ahead: float = 0.002,
    ):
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
        x = as_float(samples)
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
        raise TrajectoryRejected(
            f"the motion lasts {duration * 1e3:.3g} ms, less than one {bin_s * 1e3:g} ms bin: nothing to hear"
        )
    if duration > max_duration_s:
        raise TrajectoryRejected(
            f"the motion lasts {duration:.6g} s; executions of at most {max_duration_s:g} s are listened to"
        )


def listening_bins(
    executed: JointTrajectoryData,
    tray_speeds: Callable[[np.ndarray, np.ndarray], np.ndarray],
    bin_s: float,
    max_duration_s: float,
) -> tuple[np.ndarray, float]:
    """The bins an execution is heard in and the time of its planned peak tray speed (onsets are looked for before it).

    executed: the trajectory as the controller runs it (from the start state, validated);
    tray_speeds(q, qd): the tray's speed (m/s) at each row of q, qd (N, n), one batched call. Returns
    the bin times (s from the motion start, every `bin_s`) and the peak's time (s). Raises
    TrajectoryRejected as `check_listenable` does.
    """
    check_listenable(executed.duration, bin_s, max_duration_s)
    times = np.arange(0.0, executed.duration, bin_s)
    q, qd, _ = sample(executed, times)
    speeds = np.asarray(tray_speeds(q, qd), dtype=float)
    return times, float(times[int(np.argmax(speeds))])
