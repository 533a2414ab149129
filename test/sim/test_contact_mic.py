"""The synthetic contact microphone: levels, spectra, reproducibility and streaming."""

import numpy as np
import pytest

from tray_transport.sim.contact_mic import ContactMic, ContactMicConfig, MicDrive, friction_drive

FS = 44100


def drive(n, speed=0.0, jerk=0.0, joint_speed=0.0, friction=0.0):
    return MicDrive(np.full(n, speed), np.full(n, jerk), np.full(n, joint_speed), np.full(n, float(friction)))


def rms(x):
    return float(np.sqrt(np.mean(np.square(x.astype(float) / 32767))))


def band_rms(x, low, high):
    spectrum = np.fft.rfft(x.astype(float) / 32767)
    frequency = np.fft.rfftfreq(len(x), 1 / FS)
    band = (frequency >= low) & (frequency <= high)
    return float(np.sqrt(2 * np.sum(np.abs(spectrum[band]) ** 2)) / len(x))


def test_samples_are_int16_and_reproducible_for_a_seed():
    one = ContactMic(seed=7).render(drive(FS, speed=0.5, friction=0.3))
    two = ContactMic(seed=7).render(drive(FS, speed=0.5, friction=0.3))
    other = ContactMic(seed=8).render(drive(FS, speed=0.5, friction=0.3))
    assert one.dtype == np.int16
    assert np.array_equal(one, two) and not np.array_equal(one, other)


def test_streaming_in_blocks_equals_one_render():
    n = FS // 2
    rng = np.random.default_rng(0)
    speed = np.abs(np.sin(np.linspace(0, 3, n)))
    full_drive = MicDrive(speed, 10 * speed, 2 * speed, 0.2 * (speed > 0.5))
    batch_mic = ContactMic(seed=3)
    batch_mic.add_burst(1000, 1.0)
    batch = batch_mic.render(full_drive)
    stream_mic = ContactMic(seed=3)
    stream_mic.add_burst(1000, 1.0)
    blocks, start = [], 0
    for size in rng.integers(300, 2049, 40):
        stop = min(n, start + int(size))
        part = MicDrive(
            *(getattr(full_drive, f)[start:stop] for f in ("tray_speed", "tray_jerk", "joint_speed", "friction_drive"))
        )
        blocks.append(stream_mic.render(part))
        start = stop
        if start == n:
            break
    # Filter states and the motor phase carry over; float rounding may move a sample by 1 LSB.
    difference = np.abs(np.concatenate(blocks).astype(int) - batch[:start].astype(int))
    assert difference.max() <= 1 and np.mean(difference > 0) < 1e-3


def test_still_arm_sits_at_the_noise_floor():
    level = 20 * np.log10(rms(ContactMic(seed=1).render(drive(2 * FS))[FS // 10 :]))
    assert level == pytest.approx(-70.0, abs=1.0)


def test_friction_band_grows_with_normal_force_times_slip_speed_to_the_075():
    config = ContactMicConfig()
    quiet = band_rms(ContactMic(seed=2).render(drive(FS)), 2000, 11000)
    levels = []
    for slip_speed in (0.05, 0.2):
        amount = float(friction_drive([1.2], [slip_speed]))
        levels.append(band_rms(ContactMic(seed=2).render(drive(FS, friction=amount)), 2000, 11000))
    assert levels[0] > 10 * quiet
    assert levels[1] / levels[0] == pytest.approx((0.2 / 0.05) ** config.slip_exponent, rel=0.05)
    # Friction noise is band-limited: little of it below 500 Hz.
    loud = ContactMic(seed=2).render(drive(FS, friction=0.5))
    assert band_rms(loud, 50, 500) < 0.05 * band_rms(loud, 2000, 11000)


def test_structure_vibration_rises_with_speed_and_jerk_and_sits_in_its_modes():
    slow = ContactMic(seed=4).render(drive(FS, speed=0.2))
    fast = ContactMic(seed=4).render(drive(FS, speed=1.0))
    jerky = ContactMic(seed=4).render(drive(FS, speed=0.2, jerk=50.0))
    assert rms(fast) == pytest.approx(5 * rms(slow), rel=0.05)
    assert rms(jerky) > 2 * rms(slow)
    spectrum = np.abs(np.fft.rfft(fast.astype(float)))
    frequency = np.fft.rfftfreq(len(fast), 1 / FS)
    peak = frequency[np.argmax(spectrum)]
    assert min(abs(peak - f) for f in ContactMicConfig().mode_frequencies) < 5.0


def test_motor_tone_frequency_follows_joint_speed():
    config = ContactMicConfig()
    for joint_speed in (0.5, 2.0):
        samples = ContactMic(seed=5).render(drive(FS, joint_speed=joint_speed))
        spectrum = np.abs(np.fft.rfft(samples.astype(float)))
        frequency = np.fft.rfftfreq(len(samples), 1 / FS)
        expected = config.motor_base_hz + config.motor_hz_per_rad_s * joint_speed
        assert frequency[np.argmax(spectrum)] == pytest.approx(expected, abs=2.0)


def test_objects_do_not_change_the_background_outside_their_slips():
    n = FS
    speed = np.linspace(0.0, 1.0, n)
    sliding = (np.arange(n) > n // 2) & (np.arange(n) < 3 * n // 4)
    with_object = ContactMic(seed=9).render(MicDrive(speed, np.zeros(n), speed, 0.4 * sliding))
    object_free = ContactMic(seed=9).render(MicDrive(speed, np.zeros(n), speed, np.zeros(n)))
    before = np.arange(n) < n // 2
    assert np.array_equal(with_object[before], object_free[before])
    assert band_rms(with_object[sliding], 2000, 11000) > 3 * band_rms(object_free[sliding], 2000, 11000)


def test_piezo_high_pass_removes_the_static_offset():
    samples = ContactMic(seed=6).render(drive(FS, speed=0.8, joint_speed=1.0))
    assert abs(np.mean(samples.astype(float) / 32767)) < 1e-4


def test_a_burst_is_a_short_click():
    mic = ContactMic(seed=1)
    mic.add_burst(FS // 2, 1.0)
    samples = mic.render(drive(FS)).astype(float) / 32767
    window = samples[FS // 2 : FS // 2 + 441]
    assert np.abs(window).max() > 100 * 10 ** (-70 / 20)
    assert rms(samples[FS // 2 + 4410 :] * 32767) < 2 * 10 ** (-70 / 20)


def test_the_shipped_config_file_is_the_default():
    from tray_transport.resources import CONFIG_DIR

    assert ContactMicConfig.load(CONFIG_DIR / "contact_mic.yaml") == ContactMicConfig()
