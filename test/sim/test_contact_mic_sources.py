"""The harder synthetic microphone: a drop-in for the original, its new sources, and an exact SBR."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy import signal

from sim import original_contact_mic as original
from tray_transport.resources import CONFIG_DIR
from tray_transport.sim.contact_mic import ContactMic, ContactMicConfig, MicDrive
from tray_transport.sim.slip_trial import PhysicsRun, render_sim_trial

FS = 44100
HARDER = CONFIG_DIR / "contact_mic_realistic.yaml"


def drive(n, speed=0.0, jerk=0.0, joint_speed=0.0, friction=0.0, acceleration=0.0):
    full = lambda x: np.full(n, float(x))  # noqa: E731
    return MicDrive(full(speed), full(jerk), full(joint_speed), full(friction), full(acceleration))


def band_power(x, low=2000.0, high=12000.0, fs=FS):
    """Mean power in [low, high] Hz by an FFT mask (not the microphone's own filters)."""
    spectrum = np.fft.rfft(np.asarray(x, dtype=float))
    f = np.fft.rfftfreq(len(x), 1 / fs)
    inside = (f >= low) & (f <= high)
    return 2 * np.sum(np.abs(spectrum[inside]) ** 2) / len(x) ** 2


def test_with_its_defaults_it_renders_what_the_original_microphone_renders():
    n = FS
    speed = np.abs(np.sin(np.linspace(0, 3, n)))
    old_drive = original.MicDrive(speed, 10 * speed, 2 * speed, 0.2 * (speed > 0.5))
    new_drive = MicDrive(speed, 10 * speed, 2 * speed, 0.2 * (speed > 0.5))
    old, new = original.ContactMic(seed=3), ContactMic(seed=3)
    old.add_burst(1000, 1.0)
    new.add_burst(1000, 1.0)
    difference = np.abs(old.render(old_drive).astype(int) - new.render(new_drive).astype(int))
    assert difference.max() <= 1 and np.mean(difference > 0) < 1e-3  # float rounding of the piezo per source


def test_streaming_in_blocks_equals_one_render_with_every_new_source_on():
    config = dataclasses.replace(
        ContactMicConfig.load(HARDER), knock_rate_hz=5.0, noise_burst_rate_hz=5.0, slip_to_background_db=0.0
    )
    n = FS
    speed = np.abs(np.sin(np.linspace(0, 3, n)))
    full = MicDrive(speed, 10 * speed, 2.5 * speed, 0.2 * (speed > 0.5), 3 * speed)
    batch = ContactMic(config, seed=4).render(full)
    stream, blocks, start = ContactMic(config, seed=4), [], 0
    for size in np.random.default_rng(0).integers(300, 2049, 60):
        stop = min(n, start + int(size))
        part = MicDrive(
            *(
                getattr(full, f)[start:stop]
                for f in ("tray_speed", "tray_jerk", "joint_speed", "friction_drive", "tray_acceleration")
            )
        )
        blocks.append(stream.render(part))
        start = stop
        if start == n:
            break
    difference = np.abs(np.concatenate(blocks).astype(int) - batch[:start].astype(int))
    assert difference.max() <= 1 and np.mean(difference > 0) < 1e-3


def test_the_structure_borne_background_fills_the_sliding_band_and_rises_with_speed():
    config = dataclasses.replace(
        ContactMicConfig.load(HARDER),
        background_fluctuation_db=0.0,
        gain_drift_db=0.0,
        gear_gain=0.0,
        background_acceleration_gain=0.0,
        background_jerk_gain=0.0,
    )
    slow = ContactMic(config, seed=5).render_components(drive(FS, speed=0.25)).background
    fast = ContactMic(config, seed=5).render_components(drive(FS, speed=1.0)).background
    ratio_db = 10 * np.log10(band_power(fast[FS // 10 :]) / band_power(slow[FS // 10 :]))
    assert ratio_db == pytest.approx(20 * config.background_speed_exponent * np.log10(4.0), abs=0.3)
    # Across the band, with its resonances standing out of the broadband part.
    f, psd = signal.welch(fast[FS // 10 :], FS, nperseg=4096)
    inside = (f >= 2000) & (f <= 12000)
    assert np.all(psd[inside] > 0.01 * np.median(psd[inside]))
    for resonance in config.background_resonances[:3]:
        near = np.abs(f - resonance) < 60
        assert psd[near].max() > 3 * np.median(psd[inside])


def test_the_gear_whine_follows_the_fastest_joint():
    config = dataclasses.replace(ContactMicConfig(), gear_gain=3e-4, motor_gain=0.0, speed_gain=0.0, jerk_gain=0.0)
    for joint_speed in (1.0, 2.0):
        out = ContactMic(config, seed=6).render_components(drive(FS, joint_speed=joint_speed)).background
        f, psd = signal.welch(out, FS, nperseg=8192)
        assert f[np.argmax(psd)] == pytest.approx(config.gear_hz_per_rad_s * joint_speed, abs=10.0)


def test_gain_scales_everything_by_its_decibels():
    config = ContactMicConfig.load(HARDER)
    quiet = ContactMic(dataclasses.replace(config, gain_drift_db=0.0), seed=7).render_components(drive(FS, speed=0.8))
    loud = ContactMic(dataclasses.replace(config, gain_drift_db=0.0, gain_db=3.0), seed=7).render_components(
        drive(FS, speed=0.8)
    )
    np.testing.assert_allclose(loud.gain / quiet.gain, 10 ** (3 / 20))
    drifting = ContactMic(dataclasses.replace(config, gain_drift_db=1.0, gain_drift_s=0.05), seed=7).render_components(
        drive(FS, speed=0.8)
    )
    gain_db = 20 * np.log10(drifting.gain)
    assert 0.4 < np.std(gain_db) < 2.0 and abs(np.mean(gain_db)) < 1.5


def test_knocks_are_short_and_bursts_last_their_duration():
    config = dataclasses.replace(
        ContactMicConfig(), noise_floor_dbfs=-120.0, speed_gain=0.0, jerk_gain=0.0, motor_gain=0.0
    )
    mic = ContactMic(config, seed=8)
    mic.add_knock(FS // 4, 0.1)
    mic.add_noise_burst(FS // 2, 0.05, 0.01)
    events = mic.render_components(drive(FS)).events
    in_band = signal.sosfiltfilt(signal.butter(4, [2000, 12000], "bandpass", fs=FS, output="sos"), events)
    knock = in_band[FS // 4 : FS // 4 + int(0.005 * FS)]
    after = in_band[FS // 4 + int(0.02 * FS) : FS // 2 - 500]
    # In the sliding band a knock is over within 20 ms; below it the tray's modes ring on.
    assert np.abs(knock).max() > 0.03 and np.sqrt(np.mean(after**2)) < 1e-3 * np.abs(knock).max()
    low = events[FS // 4 + int(0.02 * FS) : FS // 4 + int(0.06 * FS)]
    assert np.sqrt(np.mean(low**2)) > 1e-3
    burst = events[FS // 2 + int(0.005 * FS) : FS // 2 + int(0.045 * FS)]
    assert np.sqrt(np.mean(burst**2)) == pytest.approx(0.01, rel=0.15)
    assert np.sqrt(np.mean(in_band[FS // 2 + int(0.06 * FS) : -500] ** 2)) < 1e-4


def test_a_trial_has_exactly_the_slip_to_background_ratio_asked_for():
    """Measured apart: the object trial less the object-free trial (same seed, clicks off) is the slip noise."""
    config = dataclasses.replace(ContactMicConfig.load(HARDER), burst_gain=0.0)
    times = np.arange(-0.1, 1.0, 1 / 2000)
    speed = np.clip(times, 0, None)
    slip = np.where((times > 0.4) & (times < 0.7), 0.05, 0.0)[:, None]
    physics = PhysicsRun(
        times,
        speed,
        np.full(len(times), 1.0),
        np.zeros(len(times)),
        speed,
        np.ones((len(times), 1)),
        slip,
        [],
        [],
        [],
        1.0,
    )
    physics.episodes = lambda: [(0.4, 0.7)]  # the slip's interval, as the tray physics would report it
    free = PhysicsRun(
        times,
        speed,
        np.full(len(times), 1.0),
        np.zeros(len(times)),
        speed,
        np.ones((len(times), 1)),
        np.zeros_like(slip),
        [],
        [],
        [],
        1.0,
    )
    for sbr in (0.0, -10.0):
        with_slip = render_sim_trial(physics, config, seed=9, sbr_db=sbr)
        without = render_sim_trial(free, config, seed=9)
        a, b = (int(round((t + 0.1) * FS)) for t in (0.4, 0.7))
        noise = with_slip.audio[a:b].astype(float) - without.audio[a:b].astype(float)
        measured = 10 * np.log10(band_power(noise) / band_power(without.audio[a:b].astype(float)))
        assert measured == pytest.approx(sbr, abs=0.3)
        assert with_slip.sbr_db == pytest.approx(sbr, abs=1e-6)


def test_the_config_files_hold_only_known_fields_and_the_workcell_s_keeps_the_new_sources_off(tmp_path):
    config = ContactMicConfig.load(HARDER)
    assert config.background_gain > 0 and config.slip_to_background_db == 0.0
    assert ContactMicConfig.load(CONFIG_DIR / "contact_mic.yaml") == ContactMicConfig()
    (tmp_path / "bad.yaml").write_text(HARDER.read_text() + "no_such_field: 1\n")
    with pytest.raises(ValueError, match="unknown contact microphone settings"):
        ContactMicConfig.load(tmp_path / "bad.yaml")
