"""An independent contact-microphone generator, for evaluating the slip detector only.

Written apart from the project's synthetic microphone (tray_transport.sim.contact_mic, IIR
resonators and Butterworth bands) with other code and other spectral shapes, so that a detector
tuned on that microphone is measured on sounds it was not tuned on. Synthesis by linear-phase FIR
filters designed from magnitude responses (scipy.signal.firwin2, applied by FFT convolution),
additive sines and damped-sine modal bursts:

- structure-borne background: two spectra of its own -- a pink tilt (-4.5 dB/octave) with
  resonances at slow speed, a flatter tilt (-1.5 dB/octave) with the same resonances and a broad
  hump at 6-9 kHz at speed -- cross-faded with the tray speed, at a level of
  `background_db` + 20 p log10(v / 1 m/s) in 2-12 kHz (p = `background_speed_exponent`), raised by
  acceleration as sqrt(1 + (|a| / a0)^2); six resonances (1.6-11 kHz, Q 6-20, +4 to +14 dB)
  drawn per tray (the generator's seed);
- the execution's level: an offset drawn per execution (`execution_level_std_db`) and a slow
  modulation (three sines of 0.7-3.5 Hz, `modulation_db` RMS);
- motor/gear whine of every joint: a tone at K_j |qd_j| (K_j 1.5-3.5 kHz per rad/s, drawn per
  tray) and three harmonics at -6 dB each, amplitude in proportion to |qd_j|;
- low structure modes (80-900 Hz) driven by speed (below the sliding band: what knocks ring);
- slip noise: its own shape (2nd-order high-pass at 1.2 kHz, +2 dB/octave above, a low-pass at
  16 kHz), amplitude in proportion to sum_j sqrt(N_j) |v_slip,j|^0.5 (its own level law) with a
  30 % random roughness modulation; a tick at the onset of a slip with probability
  `onset_tick_probability` (0.5-2 ms decay, 0 to +10 dB over the background's peak);
- knocks: 3-6 damped modes (0.3-9 kHz, 1-8 ms decay) and a 0.3 ms click, peak +10 to +30 dB
  over the background's RMS in 2-12 kHz;
- bursts: noise of a random tilt (-4 to 0 dB/octave, 100 Hz-18 kHz), 20-150 ms (log-uniform),
  0.5-5 ms attack, 2-20 ms release, -3 to +12 dB against the background in 2-12 kHz over it;
- floors: an analog one at -78 dBFS (with the gain) and the converter's at -92 dBFS (without);
- gain: `gain_db` on everything but the converter's floor.
The slip-to-background ratio (SBR) has the definition of the project's: the slip noise's power
in 2-12 kHz over the first slip episode against the background's (everything but slip sounds)
over it, measured here with an FFT band mask; the slip noise is scaled to it.

Times are s from the motion start; audio[0] is at `audio_start`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
from scipy import signal

from tray_transport.model.trajectory import JointTrajectoryData, sample
from tray_transport.sim.slip_trial import PhysicsRun

BAND = (2000.0, 12000.0)


@dataclasses.dataclass(frozen=True)
class GeneratorConfig:
    sample_rate: int = 44100
    tray_seed: int = 7  # draws the resonances and the gear ratios: one tray
    background_db: float = -60.0  # dBFS in 2-12 kHz at 1 m/s
    background_speed_exponent: float = 1.3
    acceleration_reference: float = 3.0  # m/s^2, a0
    execution_level_std_db: float = 0.7
    modulation_db: float = 0.5
    whine_db: float = -68.0  # dBFS amplitude of a fundamental at 1 rad/s
    low_modes_db: float = -45.0  # dBFS of the low structure modes at 1 m/s
    onset_tick_probability: float = 0.5
    analog_floor_dbfs: float = -78.0
    converter_floor_dbfs: float = -92.0
    gain_db: float = 0.0


def _fir(frequencies: np.ndarray, gains_db: np.ndarray, fs: int, taps: int = 1023) -> np.ndarray:
    """A linear-phase FIR with the given magnitude response (dB at Hz), scaled to unit power in BAND for white noise."""
    grid = np.concatenate([[0.0], np.clip(frequencies, 1.0, fs / 2 - 1.0), [fs / 2]])
    gains = np.concatenate([[gains_db[0]], gains_db, [gains_db[-1]]])
    order = np.argsort(grid)
    grid, gains = grid[order], gains[order]
    h = signal.firwin2(taps, grid, 10 ** (gains / 20), fs=fs)
    response_f, response = signal.freqz(h, worN=4096, fs=fs)
    inside = (response_f >= BAND[0]) & (response_f <= BAND[1])
    band_power = np.mean(np.abs(response[inside]) ** 2) * (BAND[1] - BAND[0]) / (fs / 2)
    return h / math.sqrt(band_power)


def _band_power(x: np.ndarray, fs: int) -> float:
    """Mean power of x in BAND (full scale^2), by an FFT mask."""
    if len(x) == 0:
        return 0.0
    spectrum = np.fft.rfft(x)
    f = np.fft.rfftfreq(len(x), 1.0 / fs)
    inside = (f >= BAND[0]) & (f <= BAND[1])
    return float(2.0 * np.sum(np.abs(spectrum[inside]) ** 2) / len(x) ** 2)


def _tilt(f: np.ndarray, db_per_octave: float, reference: float = 2000.0) -> np.ndarray:
    return db_per_octave * np.log2(np.maximum(f, 1.0) / reference)


class IndependentMic:
    """One tray's generator (its resonances and gear ratios from `tray_seed`)."""

    def __init__(self, config: GeneratorConfig = GeneratorConfig()):
        self.config = config
        fs = config.sample_rate
        rng = np.random.default_rng(config.tray_seed)
        f = np.geomspace(50.0, fs / 2 - 10.0, 400)
        self.resonances = [
            (float(rng.uniform(1600, 11000)), float(rng.uniform(6, 20)), float(rng.uniform(4, 14))) for _ in range(6)
        ]
        peaks = np.zeros_like(f)
        for centre, quality, gain in self.resonances:
            peaks = np.maximum(peaks, gain / (1.0 + (quality * (f / centre - centre / f)) ** 2))
        self.slow_filter = _fir(f, _tilt(f, -4.5) + peaks, fs)
        hump = 6.0 * np.exp(-0.5 * ((f - 7500.0) / 1200.0) ** 2)
        self.fast_filter = _fir(f, _tilt(f, -1.5) + peaks + hump, fs)
        slip_shape = -10 * np.log10(1 + (1200.0 / f) ** 4) + _tilt(f, 2.0) - 10 * np.log10(1 + (f / 16000.0) ** 8)
        self.slip_filter = _fir(f, slip_shape, fs)
        self.gear = rng.uniform(1500.0, 3500.0, 6)  # Hz per rad/s, per joint
        self.low_modes = [(float(rng.uniform(80, 900)), float(rng.uniform(15, 40))) for _ in range(4)]

    # -------------------------------------------------------------------------------------
    def render(
        self,
        executed: JointTrajectoryData,
        physics: PhysicsRun,
        seed: int,
        sbr_db: float | None = 0.0,
        knocks: Sequence[float] = (),
        bursts: Sequence[float] = (),
        gain_db: float | None = None,
    ) -> tuple[np.ndarray, float, dict]:
        """(float32 audio, audio_start s, info) for one execution with its physics (the slip's truth).

        knocks / bursts: times (s) at which one starts (their other draws from `seed`).
        """
        config = self.config
        fs = config.sample_rate
        rng = np.random.default_rng([seed, 99])
        start, end = float(physics.times[0]), float(physics.times[-1])
        n = int(math.floor((end - start) * fs))
        t = start + np.arange(n) / fs
        speed = np.interp(t, physics.times, physics.tray_speed)
        acceleration = np.interp(t, physics.times, physics.tray_acceleration)
        # Joint speeds from the executed motion (at 1 kHz, interpolated).
        coarse = np.arange(start, end + 1e-3, 1e-3)
        _, qd, _ = sample(executed, np.maximum(coarse, 0.0))
        qd[coarse < 0.0] = 0.0
        joint_speed = np.column_stack([np.interp(t, coarse, np.abs(qd[:, j])) for j in range(qd.shape[1])])

        # Background level and spectrum.
        level_db = config.background_db + 20 * config.background_speed_exponent * np.log10(np.maximum(speed, 1e-3))
        level_db += 5 * np.log10(1 + (acceleration / config.acceleration_reference) ** 2)
        execution_offset = rng.normal(0.0, config.execution_level_std_db)
        phases = rng.uniform(0, 2 * np.pi, 3)
        rates = rng.uniform(0.7, 3.5, 3)
        modulation = (
            config.modulation_db * math.sqrt(2 / 3) * sum(np.sin(2 * np.pi * r * t + p) for r, p in zip(rates, phases))
        )
        amplitude = 10 ** ((level_db + execution_offset + modulation) / 20) * (speed > 1e-3)
        mix = np.clip(speed / 1.0, 0.0, 1.0)
        slow = signal.fftconvolve(rng.standard_normal(n), self.slow_filter, mode="same")
        fast = signal.fftconvolve(rng.standard_normal(n), self.fast_filter, mode="same")
        background = amplitude * (np.sqrt(1 - mix) * slow + np.sqrt(mix) * fast)
        # Whine of every joint.
        for j in range(joint_speed.shape[1]):
            base = self.gear[j] * joint_speed[:, j]
            phase = 2 * np.pi * np.cumsum(base) / fs + rng.uniform(0, 2 * np.pi)
            for harmonic in range(1, 5):
                audible = harmonic * base < 0.45 * fs
                background += (
                    audible
                    * 10 ** ((config.whine_db - 6 * (harmonic - 1)) / 20)
                    * joint_speed[:, j]
                    * np.sin(harmonic * phase)
                )
        # Low structure modes.
        low = np.zeros(n)
        excitation = rng.standard_normal(n) * speed * 10 ** (config.low_modes_db / 20)
        for centre, quality in self.low_modes:
            b, a = signal.iirpeak(centre, quality, fs)
            low += signal.lfilter(b, a, excitation) * math.sqrt(quality)
        background += low
        analog_floor = 10 ** (config.analog_floor_dbfs / 20) * rng.standard_normal(n)

        # The slip.
        slip = np.zeros(n)
        drive = np.zeros(n)
        if physics.slip_speed.shape[1]:
            law = np.sum(np.sqrt(np.maximum(physics.normal_force, 0.0)) * np.sqrt(physics.slip_speed), axis=1)
            drive = np.interp(t, physics.times, law)
        if np.any(drive > 0):
            rough = signal.sosfilt(signal.butter(2, 100.0, fs=fs, output="sos"), rng.standard_normal(n))
            rough = 1 + 0.3 * rough / max(np.std(rough), 1e-12)
            slip = drive * np.maximum(rough, 0.0) * signal.fftconvolve(rng.standard_normal(n), self.slip_filter, "same")
        ticks = np.zeros(n)
        info: dict = {"execution_offset_db": execution_offset, "sbr_db": None, "ticks": []}
        episodes = physics.episodes()
        if episodes:
            a, b = (int(round((x - start) * fs)) for x in episodes[0])
            b = max(b, a + 16)
            reference = _band_power(background[a:b] + analog_floor[a:b], fs)
            if sbr_db is not None:
                slip *= math.sqrt(10 ** (sbr_db / 10) * reference / max(_band_power(slip[a:b], fs), 1e-30))
            info["sbr_db"] = 10 * math.log10(max(_band_power(slip[a:b], fs), 1e-30) / max(reference, 1e-30))
            for onset in [x for item in physics.truth for x in item.slip_onsets]:
                if rng.random() < config.onset_tick_probability:
                    k = int(round((onset - start) * fs))
                    rms = math.sqrt(max(_band_power(background[max(0, k - 441) : k + 441], fs), 1e-16))
                    peak = 3 * rms * 10 ** (rng.uniform(0, 10) / 20)
                    length = int(0.02 * fs)
                    decay = rng.uniform(0.0005, 0.002) * fs
                    envelope = peak * np.exp(-np.arange(length) / decay)
                    stop = min(n, k + length)
                    ticks[k:stop] += envelope[: stop - k] * rng.standard_normal(stop - k)
                    info["ticks"].append(onset)
        # Knocks and bursts without slips.
        events = np.zeros(n)
        for when in knocks:
            events += self._knock(when, start, n, background, rng)
        for when in bursts:
            events += self._burst(when, start, n, background, rng)
        gain = 10 ** ((config.gain_db if gain_db is None else gain_db) / 20)
        converter = 10 ** (config.converter_floor_dbfs / 20) * rng.standard_normal(n)
        audio = gain * (background + analog_floor + slip + ticks + events) + converter
        return np.clip(audio, -1.0, 1.0).astype(np.float32), start, info

    def _knock(self, when: float, start: float, n: int, background: np.ndarray, rng) -> np.ndarray:
        fs = self.config.sample_rate
        k = int(round((when - start) * fs))
        length = int(0.05 * fs)
        stop = min(n, k + length)
        if stop <= k:
            return np.zeros(n)
        tau = np.arange(stop - k) / fs
        shape = np.zeros(stop - k)
        for _ in range(int(rng.integers(3, 7))):
            f = math.exp(rng.uniform(math.log(300), math.log(9000)))
            shape += (
                rng.uniform(0.3, 1.0)
                * np.exp(-tau / rng.uniform(0.001, 0.008))
                * np.sin(2 * np.pi * f * tau + rng.uniform(0, 6.3))
            )
        shape += 2 * np.exp(-tau / 0.0003) * rng.standard_normal(stop - k)
        rms = math.sqrt(max(_band_power(background[max(0, k - 2205) : k + 2205], fs), 1e-16))
        peak = rms * 10 ** (rng.uniform(10, 30) / 20)
        out = np.zeros(n)
        out[k:stop] = peak * shape / max(np.abs(shape).max(), 1e-12)
        return out

    def _burst(self, when: float, start: float, n: int, background: np.ndarray, rng) -> np.ndarray:
        fs = self.config.sample_rate
        k = int(round((when - start) * fs))
        duration = math.exp(rng.uniform(math.log(0.02), math.log(0.15)))
        length = int(duration * fs)
        stop = min(n, k + length)
        if stop <= k:
            return np.zeros(n)
        f = np.geomspace(50.0, fs / 2 - 10.0, 200)
        shape_db = (
            _tilt(f, rng.uniform(-4.0, 0.0))
            - 10 * np.log10(1 + (100.0 / f) ** 4)
            - 10 * np.log10(1 + (f / 18000.0) ** 8)
        )
        noise = signal.fftconvolve(rng.standard_normal(stop - k + 2048), _fir(f, shape_db, fs, 511), "same")[
            1024 : 1024 + stop - k
        ]
        attack, release = rng.uniform(0.0005, 0.005) * fs, rng.uniform(0.002, 0.02) * fs
        i = np.arange(stop - k)
        envelope = np.minimum(1.0, np.minimum(i / attack, (stop - k - i) / release))
        burst = envelope * noise
        reference = _band_power(background[k:stop], fs)
        level = rng.uniform(-3.0, 12.0)
        burst *= math.sqrt(10 ** (level / 10) * max(reference, 1e-16) / max(_band_power(burst, fs), 1e-30))
        out = np.zeros(n)
        out[k:stop] = burst
        return out
