"""What the detector hears in each 2 ms bin: band powers of a 10 ms window, and the newest 2 ms's energy.

Frames are placed by timestamp on the controller's 2 ms grid, as tray_transport.acoustics does:
the Hann window of n_fft = sample_rate / frequency_resolution samples (441 at 44.1 kHz, 480 at
48 kHz: 100 Hz bins, 10 ms) for the bin at time t ends `look_ahead` after t (what a causal
detector has heard by the end of the bin). A 2 ms bin is a fractional number of samples at
44.1 kHz (88.2), so frames sit at rounded sample positions rather than at a fixed hop, which is
why this is not scipy's ShortTimeFFT (whose hop is a whole number of samples); each frame's
spectrum is scipy.fft's rfft.

Per bin:
- `power` (F,): the power in each 100 Hz bin of the sliding band (2-12 kHz: F = 100 bins, centres
  2000 ... 11900 Hz), full scale^2: the one-sided power spectral density of the windowed frame
  (|X|^2 * 2 / (fs sum w^2)) times the bin width, so that it does not depend on the sample rate
  (white noise of variance s^2 reads 2 s^2 * 100 Hz / fs in every bin). The detector groups them
  into `BandLayout.bands` bands of `bins_per_band` bins; then the bins of a reference band below
  the sliding band (300-800 Hz by default), where friction noise is quiet and knocks and bursts are not;
- `recent_energy`: the mean square (full scale^2) of the audio band-passed to the sliding band
  (a causal 4th-order Butterworth band-pass) over the newest bin_s of the frame, for the
  impulsiveness of an excess (a knock's energy sits in one or two of these, a slide's spreads).

`FrameStream` computes both causally from audio chunks fed by their sample index, and the same
code serves offline audio (`band_features`): the offline and online figures are of one detector.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.fft
from scipy import signal

SLIDING_BAND = (2000.0, 12000.0)  # Hz: where a slide is heard over the arm


@dataclasses.dataclass(frozen=True)
class BandLayout:
    """The frequency bins and bands the detector scores, and the frame geometry."""

    low: float = SLIDING_BAND[0]  # Hz, the first bin's centre
    bins_per_band: int = 10  # 100 Hz bins per band
    bands: int = 10
    frequency_resolution: float = 100.0  # Hz, the frame's bin spacing (its length is 1 / this)
    look_ahead: float = 0.002  # s: a bin's frame ends this long after its time
    bin_s: float = 0.002  # s, the detector's time bin
    # A reference band below the sliding band (0 bins: none), not evidence of a slide but of what is
    # not one: friction noise is quiet there, knocks and bursts are broadband.
    reference_low: float = 300.0  # Hz, its first bin's centre
    reference_bins: int = 6
    reference_trim: int = 1  # largest bins dropped (a tray mode, a motor tone)

    def __post_init__(self):
        if not (self.low > 0 and self.bins_per_band >= 1 and self.bands >= 1 and self.frequency_resolution > 0):
            raise ValueError(f"bad band layout {self}")
        for edge in (self.low, self.reference_low):
            if abs(edge / self.frequency_resolution - round(edge / self.frequency_resolution)) > 1e-9:
                raise ValueError(f"band edge {edge:g} Hz must be a multiple of {self.frequency_resolution:g} Hz")
        if self.reference_bins and not (
            0 <= self.reference_trim < self.reference_bins
            and self.reference_low + self.reference_bins * self.frequency_resolution <= self.low
        ):
            raise ValueError(f"the reference band must lie below the sliding band and keep a bin: {self}")

    @property
    def frequency_bins(self) -> int:
        """The sliding band's 100 Hz bins (F)."""
        return self.bins_per_band * self.bands

    @property
    def all_bins(self) -> int:
        """F + the reference band's bins: the width of BinFeatures.power."""
        return self.frequency_bins + self.reference_bins

    @property
    def levels(self) -> int:
        """Band levels: the sliding band's B and the reference band's one (if any)."""
        return self.bands + (1 if self.reference_bins else 0)

    @property
    def high(self) -> float:
        """Hz, the upper edge of the last bin."""
        return self.low + (self.frequency_bins - 0.5) * self.frequency_resolution

    def frequencies(self) -> np.ndarray:
        """(F,) Hz, the bins' centres."""
        return self.low + self.frequency_resolution * np.arange(self.frequency_bins)

    def n_fft(self, sample_rate: int) -> int:
        """Frame length in samples (441 at 44.1 kHz, 480 at 48 kHz)."""
        n_fft = int(round(sample_rate / self.frequency_resolution))
        if abs(sample_rate / n_fft - self.frequency_resolution) > 1e-9:
            raise ValueError(
                f"a sample rate of {sample_rate} Hz has no whole frame of {self.frequency_resolution:g} Hz bins"
            )
        return n_fft

    def check_rate(self, sample_rate: int) -> None:
        if self.high > 0.45 * sample_rate:
            raise ValueError(f"the bands reach {self.high:g} Hz: a sample rate of {sample_rate} Hz is too low")
        self.n_fft(sample_rate)

    def first_bin(self) -> int:
        return int(round(self.low / self.frequency_resolution))

    def reference_first_bin(self) -> int:
        return int(round(self.reference_low / self.frequency_resolution))

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclasses.dataclass
class BinFeatures:
    """Features of a run of consecutive bins."""

    bins: np.ndarray  # (n,) bin indices into the execution's bin times
    power: np.ndarray  # (n, F + R) full scale^2 per 100 Hz bin: the sliding band's F, then the reference band's R
    recent_energy: np.ndarray  # (n,) full scale^2, sliding band, newest bin_s


def _as_float(samples) -> np.ndarray:
    samples = np.asarray(samples)
    if samples.dtype == np.int16:
        return samples.astype(np.float64) / 32768.0
    return samples.astype(np.float64)


class FrameStream:
    """Causal per-bin features of one execution's audio, fed in chunks by sample index.

    `frame_ends[i]` is the sample index (of the stream) just past bin i's frame. Missing audio
    (a gap in the indices) counts as silence; audio before the first chunk too.
    """

    def __init__(self, layout: BandLayout, sample_rate: int, frame_ends: np.ndarray):
        layout.check_rate(sample_rate)
        self.layout, self.sample_rate = layout, int(sample_rate)
        self.n_fft = layout.n_fft(sample_rate)
        self.frame_ends = np.asarray(frame_ends, dtype=np.int64)
        self._window = signal.get_window("hann", self.n_fft)
        self._scale = 2.0 / (self.n_fft * float(np.sum(self._window**2)))  # PSD * bin width
        self._first = layout.first_bin()
        self._stop = self._first + layout.frequency_bins
        self._reference = slice(layout.reference_first_bin(), layout.reference_first_bin() + layout.reference_bins)
        self._recent = int(round(layout.bin_s * sample_rate))
        sos = signal.butter(2, list(SLIDING_BAND), btype="bandpass", fs=sample_rate, output="sos")
        self._bandpass, self._bandpass_zi = sos, np.zeros((sos.shape[0], 2))
        self._next_bin = 0
        first = int(self.frame_ends[0]) - self.n_fft if len(self.frame_ends) else 0
        self._start = first  # stream index of _buffer[0]
        self._buffer = np.zeros(0)
        self._filtered = np.zeros(0)
        self._fed_until = None  # stream index just past the last sample fed

    @property
    def next_bin(self) -> int:
        return self._next_bin

    @property
    def done(self) -> bool:
        return self._next_bin >= len(self.frame_ends)

    def feed(self, first_sample_index: int, samples) -> BinFeatures:
        """Add a chunk; returns the features of every bin whose frame it completes (possibly none)."""
        x = _as_float(samples)
        first = int(first_sample_index)
        end_of_buffer = self._start + len(self._buffer)
        if self._fed_until is None and first > end_of_buffer:
            # The first audio starts after the first frame begins: silence before it.
            pass
        if first < end_of_buffer:  # already have (part of) it
            x = x[end_of_buffer - first :]
            first = end_of_buffer
        gap = first - end_of_buffer
        if gap > 0:
            x = np.concatenate([np.zeros(gap), x])
        if len(x):
            filtered, self._bandpass_zi = signal.sosfilt(self._bandpass, x, zi=self._bandpass_zi)
            self._buffer = np.concatenate([self._buffer, x])
            self._filtered = np.concatenate([self._filtered, filtered])
            self._fed_until = self._start + len(self._buffer)
        return self._ready()

    def flush(self) -> BinFeatures:
        """Features of the remaining bins as if silence followed (the execution ended)."""
        if self.done:
            return self._empty()
        missing = int(self.frame_ends[-1]) - (self._start + len(self._buffer))
        if missing > 0:
            return self.feed(self._start + len(self._buffer), np.zeros(missing))
        return self._ready()

    def _empty(self) -> BinFeatures:
        return BinFeatures(np.zeros(0, dtype=int), np.zeros((0, self.layout.all_bins)), np.zeros(0))

    def _ready(self) -> BinFeatures:
        available = self._start + len(self._buffer)
        last = int(np.searchsorted(self.frame_ends, available, side="right"))
        if last <= self._next_bin:
            return self._empty()
        bins = np.arange(self._next_bin, last)
        ends = self.frame_ends[bins] - self._start  # buffer positions just past each frame
        frames = np.zeros((len(bins), self.n_fft))
        recent = np.zeros(len(bins))
        for row, end in enumerate(ends):
            begin = end - self.n_fft
            if end <= 0:
                continue
            lo = max(begin, 0)
            frames[row, lo - begin :] = self._buffer[lo:end]
            recent_lo = max(end - self._recent, 0)
            recent[row] = np.mean(self._filtered[recent_lo:end] ** 2) if end > recent_lo else 0.0
        spectrum = scipy.fft.rfft(frames * self._window, axis=1)
        spectrum = np.concatenate([spectrum[:, self._first : self._stop], spectrum[:, self._reference]], axis=1)
        power = (spectrum.real**2 + spectrum.imag**2) * self._scale
        self._next_bin = last
        self._trim()
        return BinFeatures(bins, power, recent)

    def _trim(self) -> None:
        """Let go of audio no later frame needs."""
        if self.done:
            keep_from = len(self._buffer)
        else:
            keep_from = int(self.frame_ends[self._next_bin]) - self.n_fft - self._start
        drop = max(0, min(len(self._buffer), keep_from))
        if drop:
            self._buffer, self._filtered = self._buffer[drop:], self._filtered[drop:]
            self._start += drop


def frame_ends(bin_times: np.ndarray, motion_start_index: int, sample_rate: int, layout: BandLayout) -> np.ndarray:
    """Stream sample index just past each bin's frame: the motion start's index + (t + look_ahead) * fs, rounded."""
    return motion_start_index + np.round((np.asarray(bin_times) + layout.look_ahead) * sample_rate).astype(np.int64)


def band_features(
    audio, audio_start: float, sample_rate: int, bin_times: np.ndarray, layout: BandLayout = BandLayout()
) -> BinFeatures:
    """Offline: the features of every bin of a recorded execution (audio[0] at `audio_start` s from the motion
    start)."""
    motion_start_index = int(round(-audio_start * sample_rate))  # audio index of the motion start
    stream = FrameStream(layout, sample_rate, frame_ends(bin_times, motion_start_index, sample_rate, layout))
    parts = [stream.feed(0, audio), stream.flush()]
    return BinFeatures(
        np.concatenate([p.bins for p in parts]),
        np.concatenate([p.power for p in parts]),
        np.concatenate([p.recent_energy for p in parts]),
    )
