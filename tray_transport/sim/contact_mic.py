"""A synthetic contact microphone on the tray: what a piezo pickup would hear, at 44.1 or 48 kHz.

A copy of tray_transport/sim/contact_mic.py extended with what a real tray adds (every new
source is off by default, so the defaults render what the copied file renders, sample for
sample; config/contact_mic.yaml of research/hearing turns them on). Sources, summed, scaled by
the microphone's gain, high-passed (the piezo) and quantised to int16:

- tray structure: modal resonators (narrow 4th-order band-passes, normalised to unit gain
  for white noise) excited by noise in proportion to the tray's speed and jerk;
- structure-borne background across the sliding band (new): white noise through a 2nd-order
  band-pass (`background_band`) plus resonances (`background_resonances`, 4th-order band-passes
  normalised to unit white-noise gain), excited in proportion to
  background_gain |v|^background_speed_exponent + background_acceleration_gain |a| +
  background_jerk_gain |j|, its level wandering slowly (`background_fluctuation_db`, an
  Ornstein-Uhlenbeck process in dB with correlation time `background_fluctuation_s`);
- motor/gear tone: a sine whose frequency and amplitude rise with the fastest joint's speed,
  and (new) a gear whine at `gear_hz_per_rad_s` times that speed with its harmonics, which
  sweeps through the sliding band;
- sliding friction: noise band-limited to `friction_band` with amplitude
  friction_gain * sum_j N_j |v_slip,j|^0.75 (N, m/s) while objects slide; or, with
  `slip_to_background_db` set, scaled so that its power in SBR_BAND (2-12 kHz) is that many dB
  against the background's there (its running mean over `sbr_window_s`) when the drive
  sum_j N_j |v_slip,j|^0.75 equals `slip_reference_drive`, and in proportion to the drive squared
  otherwise;
- clicks at slip onsets and arrests (decaying broadband noise);
- knocks and noise bursts without slips (new): knocks are decaying broadband clicks (decay
  `knock_decay_s`) that also ring the tray modes; bursts are white noise of `noise_burst_duration_s`
  with 2 ms ramps (an object placed, a cable tapping, a tool nearby). Either comes at Poisson
  times (`knock_rate_hz`, `noise_burst_rate_hz`) or where `add_knock` / `add_noise_burst` put it;
- a white noise floor (-70 dBFS RMS by default), before the gain (the preamplifier's);
- gain (new): `gain_db` plus a slow drift (Ornstein-Uhlenbeck in dB, `gain_drift_db` standard
  deviation, `gain_drift_s` correlation time).

Reproducible: every noise source draws from its own generator of one seed, one value per
sample, so an object-free execution with the same seed has exactly the background of the
object execution outside its slips, and streaming in blocks gives the same samples as one
long render (filter states, the motor phases and events straddling blocks carry over).
Amplitudes are in full scale (1.0 = int16 32767).

SBR, the slip-to-background ratio: the power of the slip noise in SBR_BAND over a slip's
duration divided by the background's power in SBR_BAND over the same interval (everything but
the slip's own sounds), in dB. `sim_trial.render_trial` makes it exact for the first slip of a
trial; the streaming form above holds it at the reference drive.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy import signal

from tray_transport.sim.mic_sources import Filter, OrnsteinUhlenbeck, TransientEvents, unit_bandpass

SBR_BAND = (2000.0, 12000.0)  # Hz: the band the slip-to-background ratio is defined in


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
    # Structure-borne background across the sliding band (0: none).
    background_gain: float = 0.0  # RMS (full scale) per (m/s)^background_speed_exponent
    background_speed_exponent: float = 1.0
    background_acceleration_gain: float = 0.0  # RMS per m/s^2 of tray acceleration
    background_jerk_gain: float = 0.0  # RMS per m/s^3 of tray jerk
    background_band: tuple[float, float] = (1500.0, 14000.0)  # Hz, its broadband part
    background_resonances: tuple[float, ...] = (2300.0, 3700.0, 5200.0, 7900.0, 10400.0)  # Hz
    background_resonance_quality: tuple[float, ...] = (12.0, 10.0, 14.0, 9.0, 11.0)
    background_resonance_gains: tuple[float, ...] = (1.0, 0.8, 0.6, 0.5, 0.4)  # RMS, against the broadband part's 1
    background_fluctuation_db: float = 0.0  # standard deviation of its slow level wander, dB
    background_fluctuation_s: float = 0.1  # correlation time of the wander, s
    # Gear whine: a tone at gear_hz_per_rad_s x the fastest joint's speed and its harmonics.
    gear_hz_per_rad_s: float = 1800.0  # Hz per rad/s
    gear_gain: float = 0.0  # amplitude of the fundamental per rad/s (0: none)
    gear_harmonics: tuple[float, ...] = (1.0, 0.5, 0.25)  # relative amplitude of harmonics 1, 2, 3, ...
    # The slip's level against the background (None: friction_gain sets it).
    slip_to_background_db: float | None = None  # dB in SBR_BAND at the reference drive
    slip_reference_drive: float = 0.1  # N (m/s)^0.75
    sbr_window_s: float = 0.05  # s, running mean of the background power it is held against
    # Gain of the microphone chain.
    gain_db: float = 0.0
    gain_drift_db: float = 0.0  # standard deviation of a slow gain drift, dB
    gain_drift_s: float = 30.0  # its correlation time, s
    # Knocks and noise bursts without slips.
    knock_rate_hz: float = 0.0  # Poisson rate, per second of audio
    knock_peak: tuple[float, float] = (0.02, 0.2)  # full scale, drawn log-uniformly
    knock_decay_s: float = 0.0015  # s, decay time constant
    noise_burst_rate_hz: float = 0.0
    noise_burst_rms: tuple[float, float] = (0.002, 0.02)  # full scale RMS, drawn log-uniformly
    noise_burst_duration_s: tuple[float, float] = (0.02, 0.15)  # s, drawn uniformly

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

    def __post_init__(self):
        if not (
            len(self.background_resonances)
            == len(self.background_resonance_quality)
            == len(self.background_resonance_gains)
        ):
            raise ValueError("background_resonances, _quality and _gains need one entry per resonance")
        if self.sample_rate < 2 * SBR_BAND[1] / 0.95:
            raise ValueError(f"sample_rate {self.sample_rate} Hz is too low for the {SBR_BAND[1]:g} Hz sliding band")


@dataclasses.dataclass
class MicDrive:
    """What drives the microphone, one value per audio sample (arrays of the block's length)."""

    tray_speed: np.ndarray  # m/s
    tray_jerk: np.ndarray  # m/s^3, magnitude
    joint_speed: np.ndarray  # rad/s, the fastest joint
    friction_drive: np.ndarray  # sum_j N_j |v_slip,j|^0.75, N (m/s)^0.75
    tray_acceleration: np.ndarray | None = None  # m/s^2, magnitude (None: zeros)


@dataclasses.dataclass
class MicComponents:
    """One block's sources before gain and quantisation, full scale, each (n,)."""

    background: np.ndarray  # structure, broadband background, motor and gear (after the piezo)
    friction: np.ndarray  # sliding friction noise (after the piezo)
    clicks: np.ndarray  # slip onset and arrest clicks (after the piezo)
    events: np.ndarray  # knocks and noise bursts (after the piezo)
    floor: np.ndarray  # the preamplifier's noise floor
    gain: np.ndarray  # linear gain of the chain at each sample

    def mixed(self, friction_scale: float = 1.0) -> np.ndarray:
        """The int16 samples, the friction noise scaled by `friction_scale`."""
        total = self.gain * (self.background + friction_scale * self.friction + self.clicks + self.events + self.floor)
        return np.round(np.clip(total, -1.0, 32766 / 32767) * 32767).astype(np.int16)


class ContactMic:
    """Renders the microphone signal block by block, keeping its state between blocks."""

    def __init__(self, config: ContactMicConfig = ContactMicConfig(), seed: int = 0):
        self.config = config
        # One generator per source, each drawing exactly one value per sample, so that blocks
        # of any size give the same samples and objects never change the background. The
        # first four are those of the original microphone.
        streams = np.random.SeedSequence(seed).spawn(13)
        (
            self._structure_rng,
            self._floor_rng,
            self._friction_rng,
            self._burst_rng,
            self._background_rng,
            self._fluctuation_rng,
            self._event_time_rng,
            self._knock_noise_rng,
            self._burst_noise_rng,
            self._knock_draw_rng,
            self._gain_rng,
            self._burst_draw_rng,
            self._burst_time_rng,
        ) = (np.random.default_rng(stream) for stream in streams)
        fs = config.sample_rate
        nyquist = fs / 2
        self._modes = [
            Filter(unit_bandpass(f, q, g, fs))
            for f, q, g in zip(config.mode_frequencies, config.mode_quality, config.mode_gains)
        ]
        # The same modes rung by knocks (kept apart: knocks are events, not background).
        self._knock_modes = [Filter(mode.sos.copy()) for mode in self._modes]
        low, high = config.friction_band
        self._friction_filter = Filter(
            signal.butter(4, [low, min(high, 0.95 * nyquist)], btype="bandpass", fs=fs, output="sos")
        )
        band_fraction = (min(high, 0.95 * nyquist) - low) / nyquist
        self._friction_scale = 1.0 / np.sqrt(band_fraction)
        # The piezo: one high-pass per component (it is linear), so components can be scaled after it.
        highpass = signal.butter(2, config.highpass_hz, btype="highpass", fs=fs, output="sos")
        self._highpass = {name: Filter(highpass.copy()) for name in ("background", "friction", "clicks", "events")}
        low, high = config.background_band
        broadband = signal.butter(1, [low, min(high, 0.95 * nyquist)], btype="bandpass", fs=fs, output="sos")
        broadband[0, :3] /= np.sqrt((min(high, 0.95 * nyquist) - low) * np.pi / 2 / nyquist)  # unit RMS for white
        self._background_filters = [Filter(broadband)] + [
            Filter(unit_bandpass(f, q, g, fs))
            for f, q, g in zip(
                config.background_resonances, config.background_resonance_quality, config.background_resonance_gains
            )
        ]
        self._background_norm = 1.0 / np.sqrt(1.0 + np.sum(np.square(config.background_resonance_gains)))
        self._fluctuation = OrnsteinUhlenbeck(
            config.background_fluctuation_db, config.background_fluctuation_s, fs, self._fluctuation_rng
        )
        self._gain_drift = OrnsteinUhlenbeck(config.gain_drift_db, config.gain_drift_s, fs, self._gain_rng)
        sbr_low, sbr_high = SBR_BAND
        self._sbr_band = Filter(signal.butter(4, [sbr_low, sbr_high], btype="bandpass", fs=fs, output="sos"))
        self._sbr_pole = float(np.exp(-1.0 / (config.sbr_window_s * fs)))
        self._sbr_state = np.zeros(1)
        self._motor_phase = 0.0
        self._gear_phase = np.zeros(len(config.gear_harmonics))
        self._bursts: list[tuple[int, float]] = []  # onset/arrest clicks: (start sample, peak amplitude)
        self._events = TransientEvents(
            config,
            self._event_time_rng,
            self._knock_draw_rng,
            self._burst_time_rng,
            self._burst_draw_rng,
        )
        self.samples_rendered = 0

    # Events ----------------------------------------------------------------------------------
    def add_burst(self, sample_index: int, normal_force: float) -> None:
        """A click at a slip onset or arrest, starting at the given absolute sample index."""
        self._bursts.append((int(sample_index), self.config.burst_gain * max(normal_force, 0.0)))

    def add_knock(self, sample_index: int, peak: float) -> None:
        """A knock without a slip (peak in full scale) at an absolute sample index."""
        self._events.add_knock(sample_index, peak)

    def add_noise_burst(self, sample_index: int, duration_s: float, rms: float) -> None:
        """A noise burst without a slip: `duration_s` of white noise at `rms` (full scale)."""
        self._events.add_noise_burst(sample_index, duration_s, rms)

    # Rendering -------------------------------------------------------------------------------
    def render_components(self, drive: MicDrive) -> MicComponents:
        """The next len(drive.tray_speed) samples, source by source, before gain and quantisation."""
        config = self.config
        n = len(drive.tray_speed)
        fs = config.sample_rate
        start = self.samples_rendered
        # Background: structure, motor, floor (always the same draws for the same seed).
        excitation = self._structure_rng.standard_normal(n) * (
            config.speed_gain * np.abs(drive.tray_speed) + config.jerk_gain * np.abs(drive.tray_jerk)
        )
        self._events.schedule(start, n)
        has_events = self._events.pending  # before the envelopes let go of the events that end in this block
        knock, burst = self._events.envelopes(start, n)
        events = np.zeros(n)
        if has_events:
            knock_click = knock * self._knock_noise_rng.standard_normal(n)
            events = knock_click + burst * self._burst_noise_rng.standard_normal(n)
            for mode in self._knock_modes:  # a knock rings the tray's modes too
                events = events + mode(knock_click)
        structure = np.zeros(n)
        for mode in self._modes:
            structure += mode(excitation)
        frequency = config.motor_base_hz + config.motor_hz_per_rad_s * np.abs(drive.joint_speed)
        phase = self._motor_phase + 2 * np.pi * np.cumsum(frequency) / fs
        self._motor_phase = float(phase[-1] % (2 * np.pi)) if n else self._motor_phase
        motor = config.motor_gain * np.abs(drive.joint_speed) * np.sin(phase)
        background = structure + motor
        if config.gear_gain > 0.0:
            background += self._gear_whine(drive.joint_speed)
        if self._has_broadband():
            background += self._broadband_background(drive)
        floor = 10 ** (config.noise_floor_dbfs / 20) * self._floor_rng.standard_normal(n)
        # Object sounds: sliding friction and clicks.
        band_noise = self._friction_filter(self._friction_rng.standard_normal(n))
        background = self._highpass["background"](background)
        if config.slip_to_background_db is None:
            friction = config.friction_gain * self._friction_scale * drive.friction_drive * band_noise
        else:
            friction = self._relative_friction(background + floor, drive.friction_drive, band_noise)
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
        gain_db = config.gain_db + (self._gain_drift(n) if config.gain_drift_db > 0.0 else 0.0)
        self.samples_rendered += n
        return MicComponents(
            background=background,
            friction=self._highpass["friction"](friction),
            clicks=self._highpass["clicks"](clicks),
            events=self._highpass["events"](events),
            floor=floor,
            gain=np.broadcast_to(10.0 ** (np.asarray(gain_db) / 20.0), (n,)).astype(float),
        )

    def render(self, drive: MicDrive) -> np.ndarray:
        """The next len(drive.tray_speed) samples as int16."""
        return self.render_components(drive).mixed()

    def _has_broadband(self) -> bool:
        config = self.config
        return bool(
            config.background_gain > 0 or config.background_acceleration_gain > 0 or config.background_jerk_gain > 0
        )

    def _broadband_background(self, drive: MicDrive) -> np.ndarray:
        config = self.config
        n = len(drive.tray_speed)
        acceleration = np.zeros(n) if drive.tray_acceleration is None else np.abs(drive.tray_acceleration)
        level = (
            config.background_gain * np.abs(drive.tray_speed) ** config.background_speed_exponent
            + config.background_acceleration_gain * acceleration
            + config.background_jerk_gain * np.abs(drive.tray_jerk)
        )
        if config.background_fluctuation_db > 0.0:
            level = level * 10.0 ** (self._fluctuation(n) / 20.0)
        white = self._background_rng.standard_normal(n)
        shaped = sum(f(white) for f in self._background_filters) * self._background_norm
        return level * shaped

    def _gear_whine(self, joint_speed: np.ndarray) -> np.ndarray:
        config, fs = self.config, self.config.sample_rate
        speed = np.abs(joint_speed)
        out = np.zeros(len(speed))
        step = 2 * np.pi * np.cumsum(config.gear_hz_per_rad_s * speed) / fs
        for k, relative in enumerate(config.gear_harmonics):
            harmonic = k + 1
            phase = self._gear_phase[k] + harmonic * step
            frequency = harmonic * config.gear_hz_per_rad_s * speed
            audible = frequency < 0.45 * fs
            out += np.where(audible, config.gear_gain * relative * speed * np.sin(phase), 0.0)
            if len(speed):
                self._gear_phase[k] = float(phase[-1] % (2 * np.pi))
        return out

    def _relative_friction(self, background: np.ndarray, drive: np.ndarray, band_noise: np.ndarray) -> np.ndarray:
        """Friction noise at slip_to_background_db against the running background power in SBR_BAND."""
        config = self.config
        in_band = self._sbr_band(background)
        power, self._sbr_state = signal.lfilter(
            [1.0 - self._sbr_pole], [1.0, -self._sbr_pole], in_band**2, zi=self._sbr_state
        )
        # band_noise has unit RMS over friction_band; the share of its power in SBR_BAND:
        low, high = config.friction_band
        share = max(min(high, SBR_BAND[1]) - max(low, SBR_BAND[0]), 1.0) / (high - low)
        amplitude = np.sqrt(10.0 ** (config.slip_to_background_db / 10.0) * np.maximum(power, 0.0) / share)
        return amplitude * (np.asarray(drive) / config.slip_reference_drive) * band_noise * self._friction_scale


def friction_drive(normal_forces, slip_speeds, exponent: float = 0.75) -> np.ndarray:
    """sum_j N_j |v_j|^exponent over objects (last axis): normal forces in N, slip speeds in m/s."""
    return np.sum(np.maximum(np.asarray(normal_forces), 0.0) * np.abs(np.asarray(slip_speeds)) ** exponent, axis=-1)
