"""Building blocks of the synthetic contact microphone (`contact_mic`): filters whose state carries
over blocks, a slow Ornstein-Uhlenbeck wander, and the knocks and noise bursts without slips.

Amplitudes are in full scale (1.0 = int16 32767); sample indices are absolute (since the
microphone's first sample); rates in Hz, times in s.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy import signal


def unit_bandpass(frequency: float, quality: float, gain: float, fs: float) -> np.ndarray:
    """A 4th-order band-pass of bandwidth f/Q, scaled to `gain` RMS out for white noise of unit RMS in."""
    half = 0.5 * frequency / quality
    sos = signal.butter(2, [frequency - half, frequency + half], btype="bandpass", fs=fs, output="sos")
    sos[0, :3] *= gain * np.sqrt((fs / 2) / (2 * half))
    return sos


class Filter:
    """A second-order-sections filter whose state carries over blocks."""

    def __init__(self, sos: np.ndarray):
        self.sos, self.zi = sos, np.zeros((sos.shape[0], 2))

    def __call__(self, x: np.ndarray) -> np.ndarray:
        y, self.zi = signal.sosfilt(self.sos, x, zi=self.zi)
        return y


class OrnsteinUhlenbeck:
    """A stationary AR(1) sequence of standard deviation `std` and correlation time `tau` (s), per sample."""

    def __init__(self, std: float, tau: float, fs: float, rng: np.random.Generator):
        self.rho = float(np.exp(-1.0 / (max(tau, 1e-6) * fs)))
        self.std, self.rng = std, rng
        self.state = None

    def __call__(self, n: int) -> np.ndarray:
        if n == 0:
            return np.zeros(0)
        if self.state is None:  # start in the stationary distribution: a draw before the sample draws
            self.state = float(self.rng.standard_normal() * self.std) / self.rho
        shocks = self.rng.standard_normal(n) * self.std * np.sqrt(1.0 - self.rho**2)
        zi = np.array([self.rho * self.state])
        out, _ = signal.lfilter([1.0], [1.0, -self.rho], shocks, zi=zi)
        self.state = float(out[-1])
        return out


class TransientEvents:
    """Knocks and noise bursts without slips: placed by the caller or drawn at Poisson times.

    `config` is the microphone's (ContactMicConfig: knock_rate_hz, knock_peak, knock_decay_s,
    noise_burst_rate_hz, noise_burst_rms, noise_burst_duration_s, sample_rate). Each kind draws
    its times (one uniform per sample) and its parameters from generators of its own, so that
    blocks of any size draw the same events.
    """

    def __init__(
        self,
        config: Any,
        knock_time_rng: np.random.Generator,
        knock_draw_rng: np.random.Generator,
        burst_time_rng: np.random.Generator,
        burst_draw_rng: np.random.Generator,
    ):
        self.config = config
        self._knock_time_rng, self._knock_draw_rng = knock_time_rng, knock_draw_rng
        self._burst_time_rng, self._burst_draw_rng = burst_time_rng, burst_draw_rng
        self.knocks: list[tuple[int, float]] = []  # (start sample, peak)
        self.noise_bursts: list[tuple[int, int, float]] = []  # (start sample, length in samples, RMS)

    @property
    def pending(self) -> bool:
        """Whether a block may hold an event (a rate is set, or one is placed and not over)."""
        config = self.config
        return bool(config.knock_rate_hz > 0 or config.noise_burst_rate_hz > 0 or self.knocks or self.noise_bursts)

    def add_knock(self, sample_index: int, peak: float) -> None:
        """A knock without a slip (peak in full scale) at an absolute sample index."""
        self.knocks.append((int(sample_index), float(peak)))

    def add_noise_burst(self, sample_index: int, duration_s: float, rms: float) -> None:
        """A noise burst without a slip: `duration_s` of white noise at `rms` (full scale)."""
        self.noise_bursts.append(
            (int(sample_index), max(1, int(round(duration_s * self.config.sample_rate))), float(rms))
        )

    def schedule(self, start: int, n: int) -> None:
        """Poisson knocks and bursts: one uniform draw per sample and kind, parameters drawn in event order
        (each kind from generators of its own, so that blocks of any size draw the same)."""
        config, fs = self.config, self.config.sample_rate
        for rate, kind in ((config.knock_rate_hz, "knock"), (config.noise_burst_rate_hz, "burst")):
            if rate <= 0.0:
                continue
            timing = self._knock_time_rng if kind == "knock" else self._burst_time_rng
            for offset in np.flatnonzero(timing.random(n) < rate / fs):
                draw = self._knock_draw_rng if kind == "knock" else self._burst_draw_rng
                if kind == "knock":
                    low, high = np.log(config.knock_peak)
                    self.add_knock(start + int(offset), float(np.exp(draw.uniform(low, high))))
                else:
                    low, high = np.log(config.noise_burst_rms)
                    self.add_noise_burst(
                        start + int(offset),
                        float(draw.uniform(*config.noise_burst_duration_s)),
                        float(np.exp(draw.uniform(low, high))),
                    )

    def envelopes(self, start: int, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(knock envelope, burst envelope) over the block; finished events are let go."""
        fs = self.config.sample_rate
        index = np.arange(start, start + n)
        knock = np.zeros(n)
        decay = self.config.knock_decay_s * fs
        kept = []
        for at, peak in self.knocks:
            offset = index - at
            active = offset >= 0
            knock[active] += peak * np.exp(-offset[active] / decay)
            if at + 12 * decay > start + n:
                kept.append((at, peak))
        self.knocks = kept
        burst = np.zeros(n)
        ramp = max(1, int(0.002 * fs))
        kept_bursts = []
        for at, length, rms in self.noise_bursts:
            offset = index - at
            active = (offset >= 0) & (offset < length)
            edge = np.minimum(offset[active], length - 1 - offset[active])
            burst[active] += rms * np.where(edge < ramp, 0.5 - 0.5 * np.cos(np.pi * edge / ramp), 1.0)
            if at + length > start + n:
                kept_bursts.append((at, length, rms))
        self.noise_bursts = kept_bursts
        return knock, burst
