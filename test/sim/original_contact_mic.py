"""The workcell's original synthetic contact microphone, kept as the reference that the extended
tray_transport.sim.contact_mic must reproduce with its defaults (config/contact_mic.yaml), sample for sample.

A copy, not used by the package. Its own description:

A synthetic contact microphone on the tray: what a piezo pickup would hear, at 44.1 kHz.

Sources, summed, then high-passed (the piezo) and quantised to int16:
- tray structure: modal resonators (narrow 4th-order band-passes, normalised to unit gain
  for white noise) excited by noise in proportion to the tray's speed and jerk, present with or
  without objects;
- motor/gear tone: a sine whose frequency and amplitude rise with the fastest joint's speed;
- sliding friction: noise band-limited to `friction_band` (1-12 kHz) with amplitude
  proportional to sum_j N_j |v_slip,j|^0.75 (N, m/s) while objects slide;
- bursts: short decaying broadband clicks at slip onsets and arrests;
- a white noise floor (-70 dBFS RMS by default).

Reproducible: every noise source draws from its own generator of one seed, one value per
sample, so an object-free execution with the same seed has exactly the background of the
object execution outside its slips. Streaming
in blocks gives the same samples as one long render (filter states, the motor phase and
bursts straddling blocks carry over). Amplitudes are in full scale (1.0 = int16 32767).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy import signal


@dataclasses.dataclass(frozen=True)
class ContactMicConfig:
    sample_rate: int = 44100  # Hz
    mode_frequencies: tuple[float, ...] = (95.0, 240.0, 610.0, 1450.0)  # Hz, tray structure
    mode_quality: tuple[float, ...] = (25.0, 25.0, 30.0, 40.0)  # Q of each mode
    mode_gains: tuple[float, ...] = (1.0, 0.7, 0.4, 0.2)
    speed_gain: float = 0.02  # structure excitation (full scale RMS) per m/s of tray speed
    jerk_gain: float = 2e-4  # ... per m/s^3 of tray jerk
    motor_base_hz: float = 120.0  # motor/gear tone at rest
    motor_hz_per_rad_s: float = 300.0  # its rise with the fastest joint's speed
    motor_gain: float = 2e-3  # its amplitude per rad/s
    friction_band: tuple[float, float] = (1000.0, 12000.0)  # Hz
    friction_gain: float = 0.02  # friction noise RMS per N (m/s)^0.75
    slip_exponent: float = 0.75
    burst_gain: float = 0.03  # peak of an onset/arrest click per N of normal force
    burst_duration: float = 0.004  # s, decay time constant of a click
    highpass_hz: float = 30.0  # piezo
    noise_floor_dbfs: float = -70.0  # RMS

    @classmethod
    def load(cls, path) -> ContactMicConfig:
        """From a YAML file of these fields (config/contact_mic.yaml); missing fields keep defaults."""
        import yaml

        with open(path, encoding="utf-8") as stream:
            raw = yaml.safe_load(stream) or {}
        unknown = set(raw) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise ValueError(f"unknown contact microphone settings {sorted(unknown)} in {path}")
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in raw.items()})


@dataclasses.dataclass
class MicDrive:
    """What drives the microphone, one value per audio sample (arrays of the block's length)."""

    tray_speed: np.ndarray  # m/s
    tray_jerk: np.ndarray  # m/s^3, magnitude
    joint_speed: np.ndarray  # rad/s, the fastest joint
    friction_drive: np.ndarray  # sum_j N_j |v_slip,j|^0.75, N (m/s)^0.75


class ContactMic:
    """Renders the microphone signal block by block, keeping its state between blocks."""

    def __init__(self, config: ContactMicConfig = ContactMicConfig(), seed: int = 0):
        self.config = config
        # One generator per source, each drawing exactly one value per sample, so that blocks
        # of any size give the same samples and objects never change the background.
        streams = np.random.SeedSequence(seed).spawn(4)
        self._structure_rng, self._floor_rng, self._friction_rng, self._burst_rng = (
            np.random.default_rng(stream) for stream in streams
        )
        fs = config.sample_rate
        nyquist = fs / 2
        self._modes = []
        for frequency, quality, gain in zip(config.mode_frequencies, config.mode_quality, config.mode_gains):
            # A mode: a 4th-order band-pass of bandwidth f/Q (steep skirts: the structure stays
            # below the friction band). White noise of unit RMS keeps (f/Q)/nyquist of its power
            # through it; scaled back to unit RMS so the gains read as RMS levels.
            half = 0.5 * frequency / quality
            sos = signal.butter(2, [frequency - half, frequency + half], btype="bandpass", fs=fs, output="sos")
            sos[0, :3] *= gain * np.sqrt(nyquist / (2 * half))
            self._modes.append((sos, np.zeros((sos.shape[0], 2))))
        low, high = config.friction_band
        self._friction_sos = signal.butter(4, [low, min(high, 0.95 * nyquist)], btype="bandpass", fs=fs, output="sos")
        self._friction_zi = np.zeros((self._friction_sos.shape[0], 2))
        band_fraction = (min(high, 0.95 * nyquist) - low) / nyquist
        self._friction_scale = 1.0 / np.sqrt(band_fraction)
        self._highpass_sos = signal.butter(2, config.highpass_hz, btype="highpass", fs=fs, output="sos")
        self._highpass_zi = np.zeros((self._highpass_sos.shape[0], 2))
        self._motor_phase = 0.0
        self._bursts: list[tuple[int, float]] = []  # (start sample, peak amplitude)
        self.samples_rendered = 0

    def add_burst(self, sample_index: int, normal_force: float) -> None:
        """A click at a slip onset or arrest, starting at the given absolute sample index."""
        self._bursts.append((int(sample_index), self.config.burst_gain * max(normal_force, 0.0)))

    def render(self, drive: MicDrive) -> np.ndarray:
        """The next len(drive.tray_speed) samples as int16."""
        config = self.config
        n = len(drive.tray_speed)
        fs = config.sample_rate
        start = self.samples_rendered
        # Background: structure, motor, floor (always the same draws for the same seed).
        excitation = self._structure_rng.standard_normal(n) * (
            config.speed_gain * np.abs(drive.tray_speed) + config.jerk_gain * np.abs(drive.tray_jerk)
        )
        structure = np.zeros(n)
        for k, (sos, zi) in enumerate(self._modes):
            out, zi_new = signal.sosfilt(sos, excitation, zi=zi)
            structure += out
            self._modes[k] = (sos, zi_new)
        frequency = config.motor_base_hz + config.motor_hz_per_rad_s * np.abs(drive.joint_speed)
        phase = self._motor_phase + 2 * np.pi * np.cumsum(frequency) / fs
        self._motor_phase = float(phase[-1] % (2 * np.pi)) if n else self._motor_phase
        motor = config.motor_gain * np.abs(drive.joint_speed) * np.sin(phase)
        floor = 10 ** (config.noise_floor_dbfs / 20) * self._floor_rng.standard_normal(n)
        # Object sounds: sliding friction and clicks.
        band_noise, self._friction_zi = signal.sosfilt(
            self._friction_sos, self._friction_rng.standard_normal(n), zi=self._friction_zi
        )
        friction = config.friction_gain * self._friction_scale * drive.friction_drive * band_noise
        envelope = np.zeros(n)
        decay = config.burst_duration * fs
        remaining = []
        for burst_start, peak in self._bursts:
            offset = np.arange(start, start + n) - burst_start
            active = offset >= 0
            envelope[active] += peak * np.exp(-offset[active] / decay)
            if burst_start + 10 * decay > start + n:
                remaining.append((burst_start, peak))
        self._bursts = remaining
        clicks = envelope * self._burst_rng.standard_normal(n)
        mixed, self._highpass_zi = signal.sosfilt(
            self._highpass_sos, structure + motor + friction + clicks, zi=self._highpass_zi
        )
        self.samples_rendered += n
        return np.round(np.clip(mixed + floor, -1.0, 32766 / 32767) * 32767).astype(np.int16)


def friction_drive(normal_forces, slip_speeds, exponent: float = 0.75) -> np.ndarray:
    """sum_j N_j |v_j|^exponent over objects (last axis): normal forces in N, slip speeds in m/s."""
    return np.sum(np.maximum(np.asarray(normal_forces), 0.0) * np.abs(np.asarray(slip_speeds)) ** exponent, axis=-1)
