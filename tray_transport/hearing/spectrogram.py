"""Binned spectrograms of contact-microphone audio, and a figure of one (the paper's Fig. 3).

A binned spectrogram (after Clarke et al. 2018) has 100 Hz frequency bins and time bins of one
controller step (2 ms). Times are seconds from the motion start; audio is int16 or float, mono.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy import signal

FREQUENCY_BIN = 100.0  # Hz

SLIDING_BAND = (2000.0, 12000.0)  # Hz: where sliding friction is heard over the arm


@dataclasses.dataclass
class BinnedSpectrogram:
    times: np.ndarray  # (T,) s, bin centres (controller steps)
    frequencies: np.ndarray  # (F,) Hz, bin centres
    log_magnitude: np.ndarray  # (T, F) log(1 + |X|) of magnitudes summed into 100 Hz bins

    def band(self, low: float, high: float) -> np.ndarray:
        return (self.frequencies >= low) & (self.frequencies <= high)


def as_float(audio: np.ndarray) -> np.ndarray:
    """Audio as float64, int16 scaled to full scale 1."""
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
    x = as_float(audio)
    n_fft = int(round(sample_rate / frequency_bin))
    padded = np.concatenate([np.zeros(n_fft), x])
    ends = np.round((np.asarray(bin_times) + look_ahead - audio_start) * sample_rate).astype(int)
    # padded[end : end + n_fft] is x[end - n_fft : end], zeros before the audio starts.
    windows = np.lib.stride_tricks.sliding_window_view(padded, n_fft)[np.clip(ends, 0, len(x))]
    spectrum = np.abs(np.fft.rfft(windows * signal.get_window("hann", n_fft), axis=1))
    frequencies = np.fft.rfftfreq(n_fft, 1.0 / sample_rate)
    return BinnedSpectrogram(np.asarray(bin_times, dtype=float), frequencies, np.log1p(spectrum))


def trial_spectrogram(
    method: str, audio: np.ndarray, audio_start: float, sample_rate: int, bin_times: np.ndarray, noise_audio=None
) -> BinnedSpectrogram:
    """The binned spectrogram of a trial as a method sees it ('stationary': after noisereduce)."""
    x = as_float(audio)
    if method == "stationary":
        import noisereduce

        x = noisereduce.reduce_noise(y=x, sr=sample_rate, y_noise=noise_audio, stationary=True)
    return binned_spectrogram(x, sample_rate, audio_start, bin_times)


def plot_onset(spectrogram: BinnedSpectrogram, profile, t_sliding: float | None, path, title: str = "") -> None:
    """A figure like the paper's Fig. 3: binned spectrogram, planned speed over it, t_sliding marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axis = plt.subplots(figsize=(8, 4.5), dpi=100)
    extent = (
        spectrogram.times[0],
        spectrogram.times[-1],
        spectrogram.frequencies[0] / 1e3,
        spectrogram.frequencies[-1] / 1e3,
    )
    decibels = 20 * np.log10(np.expm1(spectrogram.log_magnitude) + 1e-9)
    image = axis.imshow(
        decibels.T,
        origin="lower",
        aspect="auto",
        extent=extent,
        cmap="magma",
        vmin=decibels.max() - 70,
        vmax=decibels.max(),
    )
    axis.set_xlabel("time from motion start (s)")
    axis.set_ylabel("frequency (kHz)")
    figure.colorbar(image, ax=axis, pad=0.12, label="magnitude (dB)")
    speed_axis = axis.twinx()
    speed_axis.plot(profile.times, profile.speed(), color="cyan", linewidth=1.5, label="planned speed")
    speed_axis.set_ylabel("planned tray speed (m/s)")
    if t_sliding is not None:
        axis.axvline(t_sliding, color="lime", linestyle="--", linewidth=1.5)
        speed_axis.annotate(
            f"t_sliding = {t_sliding:.3f} s",
            (t_sliding, profile.speed().max() * 0.9),
            color="lime",
            xytext=(5, 0),
            textcoords="offset points",
        )
    axis.set_title(title or "binned spectrogram (100 Hz x 2 ms bins)")
    figure.tight_layout()
    figure.savefig(path)
    plt.close(figure)
