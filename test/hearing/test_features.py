"""Band features: calibrated powers at either sample rate, frame placement by timestamp, streaming = offline."""

from __future__ import annotations

import numpy as np
import pytest

from tray_transport.hearing.band_features import BandLayout, FrameStream, band_features, frame_ends
from tray_transport.hearing.motion_state import bin_times


@pytest.mark.parametrize("rate", [44100, 48000])
def test_white_noise_reads_its_power_spectral_density_in_every_bin(rate):
    sigma = 0.01
    audio = sigma * np.random.default_rng(1).standard_normal(rate * 2)
    features = band_features(audio, 0.0, rate, bin_times(1.8, 0, 0) + 0.05)
    expected = 2 * sigma**2 * 100.0 / rate  # one-sided PSD times the 100 Hz bin width
    assert np.mean(features.power) == pytest.approx(expected, rel=0.03)
    # The band-passed energy of the newest 2 ms: the variance in 2-12 kHz, 10/22.05 (or 10/24) of it.
    assert np.mean(features.recent_energy) == pytest.approx(sigma**2 * 10000 / (rate / 2), rel=0.15)


@pytest.mark.parametrize("rate", [44100, 48000])
def test_a_tone_reads_its_power(rate):
    amplitude, frequency = 0.1, 5000.0
    t = np.arange(rate) / rate
    features = band_features(amplitude * np.sin(2 * np.pi * frequency * t), 0.0, rate, bin_times(0.8, 0, 0) + 0.1)
    assert np.mean(features.power.sum(axis=1)) == pytest.approx(amplitude**2 / 2, rel=0.02)
    peak = BandLayout().frequencies()[np.argmax(features.power.mean(axis=0))]
    assert peak == pytest.approx(frequency, abs=100.0)


def test_a_frame_hears_an_impulse_from_the_bin_whose_window_reaches_it():
    rate, layout = 44100, BandLayout()
    times = bin_times(0.2, 0, 0)
    audio = np.zeros(rate // 2)
    impulse = 4410 + 37  # sample index of the click; audio[0] is the motion start
    audio[impulse] = 1.0
    features = band_features(audio, 0.0, rate, times, layout)
    ends = frame_ends(times, 0, rate, layout)
    heard = features.power.sum(axis=1) > 0
    first = int(np.argmax(heard))
    assert ends[first] > impulse >= ends[first - 1]  # the first frame whose window ends past it
    assert not heard[:first].any()
    # It lies in the frames whose 441-sample window covers it, and no others.
    covering = (ends > impulse) & (ends - layout.n_fft(rate) <= impulse)
    np.testing.assert_array_equal(heard, covering)


def test_chunks_of_any_size_give_the_offline_features_and_gaps_are_silence():
    rate, layout = 44100, BandLayout()
    rng = np.random.default_rng(2)
    audio = rng.standard_normal(rate)
    times = bin_times(0.8, 0.05, 0)
    start_index = 3000
    offline = band_features(audio, -start_index / rate, rate, times, layout)
    stream = FrameStream(layout, rate, frame_ends(times, start_index, rate, layout))
    parts, begin = [], 0
    while begin < len(audio):
        size = int(rng.integers(1, 3000))
        parts.append(stream.feed(begin, audio[begin : begin + size]))
        begin += size
    parts.append(stream.flush())
    power = np.concatenate([p.power for p in parts])
    np.testing.assert_allclose(power, offline.power, rtol=1e-10, atol=1e-20)
    # A dropout: the frames hear zeros where the chunk is missing.
    gapped = audio.copy()
    gapped[20000:21000] = 0.0
    stream = FrameStream(layout, rate, frame_ends(times, start_index, rate, layout))
    parts = [stream.feed(0, audio[:20000]), stream.feed(21000, audio[21000:]), stream.flush()]
    np.testing.assert_allclose(
        np.concatenate([p.power for p in parts]),
        band_features(gapped, -start_index / rate, rate, times, layout).power,
        rtol=1e-10,
        atol=1e-20,
    )


def test_a_sample_rate_too_low_for_the_bands_is_refused():
    with pytest.raises(ValueError, match="too low"):
        BandLayout().check_rate(22050)
    with pytest.raises(ValueError, match="whole frame"):
        BandLayout().n_fft(44123)
