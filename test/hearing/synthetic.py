"""Synthetic executions for the detector's tests: known motion states and audio whose every part is known.

The background is white noise whose RMS follows the tray speed, RMS = BASE * (0.2 + v / (1 m/s));
a slide adds white noise above 1 kHz from its onset at a given slip-to-background ratio; a knock is a 1.5 ms
decaying click; a burst is a stretch of white noise. States are made directly (no robot), with
one object whose demand ratio is given per bin.
"""

from __future__ import annotations

import numpy as np
from scipy import signal

from tray_transport.hearing.band_features import BandLayout, band_features
from tray_transport.hearing.motion_calibration import LEAD_S, TAIL_S, CalibrationExecution, calibrate
from tray_transport.hearing.motion_state import MotionStates, bin_times

BASE = 1e-3  # full scale RMS of the background at rest-ish
FRICTION_LOW_HZ = 1000.0  # Hz, the lower edge of a slide's noise


def states(duration: float, peak_speed: float, ratio=0.8, name: str = "cube") -> MotionStates:
    """A rest-to-rest motion with v(t) = peak sin(pi t / duration) and the object's demand ratio (scalar or
    a function of time)."""
    times = bin_times(duration, LEAD_S, TAIL_S)
    inside = (times >= 0) & (times <= duration)
    speed = np.where(inside, peak_speed * np.sin(np.pi * np.clip(times / duration, 0, 1)), 0.0)
    acceleration = np.abs(np.gradient(speed, times))
    jerk = np.abs(np.gradient(acceleration, times))
    joints = np.outer(speed, np.linspace(0.5, 1.5, 6))
    demand = ratio(times) if callable(ratio) else np.where(inside, float(ratio), 0.0)
    return MotionStates(
        times,
        speed,
        acceleration,
        jerk,
        joints,
        np.abs(np.gradient(joints, times, axis=0)),
        (name,),
        np.asarray(demand, dtype=float)[:, None],
        speed[:, None].copy(),
        duration,
    )


def background(states_: MotionStates, sample_rate: int, seed: int) -> tuple[np.ndarray, float]:
    """(audio, audio_start): white noise following the speed, from -LEAD_S to the end + TAIL_S."""
    rng = np.random.default_rng(seed)
    start = float(states_.times[0])
    n = int(round((states_.times[-1] + 0.01 - start) * sample_rate))
    t = start + np.arange(n) / sample_rate
    rms = BASE * (0.2 + np.interp(t, states_.times, states_.tray_speed))
    return rms * rng.standard_normal(n), start


def add_slide(audio, audio_start, sample_rate, onset: float, duration: float, sbr_db: float, seed: int, states_):
    """Friction noise from `onset` for `duration` s at sbr_db against the background's expected power in the
    sliding band: white noise above FRICTION_LOW_HZ (friction noise is heard above the arm's band; the
    detector's reference band below it tells a broadband burst from a slide)."""
    rng = np.random.default_rng(seed + 1000)
    out = audio.copy()
    a, b = int(round((onset - audio_start) * sample_rate)), int(round((onset + duration - audio_start) * sample_rate))
    t = audio_start + np.arange(a, b) / sample_rate
    rms = BASE * (0.2 + np.interp(t, states_.times, states_.tray_speed))
    highpass = signal.butter(4, FRICTION_LOW_HZ, btype="highpass", fs=sample_rate, output="sos")
    kept = 1.0 - FRICTION_LOW_HZ / (sample_rate / 2)  # of white noise's power, above the cut
    noise = signal.sosfilt(highpass, rng.standard_normal(b - a)) / np.sqrt(kept)
    out[a:b] += rms * 10 ** (sbr_db / 20) * noise
    return out


def add_knock(audio, audio_start, sample_rate, when: float, peak: float, seed: int, decay: float = 0.0015):
    rng = np.random.default_rng(seed + 2000)
    out = audio.copy()
    a = int(round((when - audio_start) * sample_rate))
    k = np.arange(int(max(0.02, 8 * decay) * sample_rate))
    out[a : a + len(k)] += peak * np.exp(-k / (decay * sample_rate)) * rng.standard_normal(len(k))
    return out


def add_burst(audio, audio_start, sample_rate, when: float, duration: float, rms: float, seed: int):
    rng = np.random.default_rng(seed + 3000)
    out = audio.copy()
    a, b = int(round((when - audio_start) * sample_rate)), int(round((when + duration - audio_start) * sample_rate))
    out[a:b] += rms * rng.standard_normal(b - a)
    return out


def execution(states_: MotionStates, sample_rate: int, seed: int, motion: str) -> CalibrationExecution:
    audio, start = background(states_, sample_rate, seed)
    power = band_features(audio, start, sample_rate, states_.times, BandLayout()).power
    return CalibrationExecution(states_, power, motion, sample_rate, len(states_) * 0.002)


def calibration(sample_rate: int = 44100, count: int = 10):
    """A calibration on `count` object-free executions of different motions (peak speeds 0.3-1.2 m/s)."""
    executions = [
        execution(states(0.8 + 0.05 * k, 0.3 + 0.9 * k / max(count - 1, 1)), sample_rate, 100 + k, f"m{k}")
        for k in range(count)
    ]
    return calibrate(executions)
