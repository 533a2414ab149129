"""What the view draws, from plain data: the arm's link origins, the microphone's rolling spectrogram
and the friction margin along a trajectory. No rclpy, no viser: tested on its own."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin
from matplotlib import colormaps
from numpy.typing import ArrayLike
from scipy.signal import stft

from tray_transport.model.description import UR_LINK_NAMES
from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import BASE_FROM_BASE_LINK, TrayRobot
from tray_transport.model.trajectory import JointTrajectoryData, sample
from tray_transport.physics.friction import FrictionModel, friction_margin

ROW_BINS = 4  # frequency bins averaged into one row of the spectrogram (86 Hz a row at 44.1 kHz)
ARM_LINKS = ("base_link", *UR_LINK_NAMES, "tool0")  # the stick figure, base to flange


class ArmSkeleton:
    """The origins of the arm's links (ARM_LINKS, base to tool0) in `base` (m), for a stick figure of
    the arm (six points a refresh, lighter to stream than the URDF's cylinders). Constant model, own scratch data."""

    def __init__(self, robot: TrayRobot):
        self.model = robot.model
        self.data = self.model.createData()
        self.frames = [self.model.getFrameId(name) for name in ARM_LINKS]

    def origins(self, q: ArrayLike) -> np.ndarray:
        """(len(ARM_LINKS), 3) link origins in `base` at joint positions q (rad, the model's order)."""
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        in_base_link = np.array([self.data.oMf[f].translation for f in self.frames])
        return in_base_link @ BASE_FROM_BASE_LINK.T


class SpectrogramStrip:
    """The last `seconds` of a mono stream as a spectrogram image: frequency up, time to the right.

    Samples are placed by their index in the stream (AudioChunk.first_sample_index), so that a gap
    shows as silence and the clock (real or simulated) does not matter. One column per `window`
    samples (46 ms at 44.1 kHz), rows of ROW_BINS bins up to `max_hz` (the friction band reaches 12 kHz);
    levels in dB, colour-mapped (viridis) from the strip's quietest 5 % (at most `floor_db` lower)
    to its loudest 0.5 %, so that a motor tone's few bins do not set the scale.
    """

    def __init__(self, sample_rate: int, seconds: float = 10.0, window: int = 2048, max_hz: float = 12000.0):
        self.sample_rate, self.window = int(sample_rate), int(window)
        self.length = int(round(seconds * sample_rate))
        self.samples = np.zeros(self.length, dtype=np.float32)
        self.end_index = 0  # stream index one past the newest sample held
        self.bins = int(np.searchsorted(np.fft.rfftfreq(self.window, 1.0 / sample_rate), max_hz))
        self.floor_db = 60.0
        self._colours = (colormaps["viridis"](np.linspace(0.0, 1.0, 256))[:, :3] * 255).astype(np.uint8)

    def add(self, first_sample_index: int, samples: ArrayLike) -> None:
        """Samples of the stream from `first_sample_index` on (a later index than the newest leaves a gap)."""
        samples = np.asarray(samples, dtype=np.float32).ravel()
        end = first_sample_index + len(samples)
        if end <= self.end_index - self.length:
            return  # older than the strip
        shift = max(0, end - self.end_index)
        if shift:
            self.samples = np.roll(self.samples, -min(shift, self.length))
            self.samples[-min(shift, self.length) :] = 0.0
            self.end_index = end
        start = first_sample_index - (self.end_index - self.length)
        keep = slice(max(0, -start), len(samples))
        self.samples[max(0, start) : max(0, start) + len(samples[keep])] = samples[keep]

    def column_of(self, sample_index: int) -> float | None:
        """The image column of a stream sample (None outside the strip)."""
        offset = sample_index - (self.end_index - self.length)
        if not 0 <= offset < self.length:
            return None
        return offset / self.window

    def image(self) -> np.ndarray:
        """(rows, columns, 3) uint8 RGB, lowest frequency at the bottom row."""
        _, _, spectrum = stft(self.samples, nperseg=self.window, noverlap=0, boundary=None)
        power = np.abs(spectrum[: self.bins - self.bins % ROW_BINS]) ** 2
        level = 10.0 * np.log10(power.reshape(-1, ROW_BINS, power.shape[1]).mean(axis=1) + 1e-20)
        top = float(np.percentile(level, 99.5))  # a tone's few bins do not set the scale
        bottom = max(top - self.floor_db, float(np.percentile(level, 5)))
        scaled = np.clip((level - bottom) / max(top - bottom, 1e-6), 0.0, 1.0)
        return self._colours[(scaled[::-1] * 255).astype(np.uint8)]


def margin_over_time(
    robot: TrayRobot,
    trajectory: JointTrajectoryData,
    objects: Sequence[TransportedObject],
    model: FrictionModel | None = FrictionModel(),
    rate: float = 100.0,
) -> tuple[np.ndarray, np.ndarray]:
    """The smallest friction margin mu s - ||t|| over the objects (m/s^2) along `trajectory` (from its
    first point, columns in robot.joint_names order) at `rate` Hz: (times s, margins). Below 0 an
    object slides, under `model` (FrictionModel() is Coulomb)."""
    times = np.append(np.arange(0.0, trajectory.duration, 1.0 / rate), trajectory.duration)
    if not objects:
        return times, np.full(len(times), np.nan)
    q, qd, qdd = sample(trajectory, times)
    centroids = np.array([o.centroid for o in objects], dtype=float)
    margins, _ = friction_margin(robot, q, qd, qdd, centroids, [o.mu_s for o in objects], model)
    return times, margins.min(axis=1)
