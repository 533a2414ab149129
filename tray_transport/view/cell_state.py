"""What the view draws, from plain data: the arm's link origins, the microphone's rolling spectrogram
and the friction margin along a trajectory. No rclpy, no viser: tested on its own."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin
from matplotlib import colormaps
from numpy.typing import ArrayLike

from tray_transport.model.description import UR_LINK_NAMES
from tray_transport.model.link_transforms import LinkTransforms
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


class JointsFromTf:
    """The arm's joint positions (rad, robot.joint_names order) read off its links' transforms on /tf,
    so that a viewer follows the arm at the TF rate (50 Hz) instead of /joint_states' (500 Hz; 2,850 in
    fast mode), as RViz does. Each arm link turns about its own z: its rotation in the parent frame TF
    gives it is C_i Rz(q_i), C_i its rotation at q = 0 (from the same LinkTransforms the driver
    publishes), so q_i = the angle of C_i^T R_i about z.
    """

    def __init__(self, robot: TrayRobot):
        zero = np.zeros(robot.model.nq)
        at_zero = {t.child: t.matrix[:3, :3].copy() for t in LinkTransforms(robot.model).moving(zero)}
        # child link name -> (index in robot.joint_names, its rotation in its TF parent at q = 0)
        self._links = {link.name: (index, at_zero[link.name]) for index, link in enumerate(robot.config.links)}

    @property
    def links(self) -> tuple[str, ...]:
        return tuple(self._links)

    def positions(self, rotations: dict[str, np.ndarray]) -> np.ndarray | None:
        """q from {child frame: its 3x3 rotation in its parent frame}; None unless every arm link is there."""
        if not all(name in rotations for name in self._links):
            return None
        q = np.empty(len(self._links))
        for name, (index, origin) in self._links.items():
            turn = origin.T @ rotations[name]
            q[index] = np.arctan2(turn[1, 0], turn[0, 0])
        return q


class SpectrogramStrip:
    """The last `seconds` of a mono stream as a spectrogram image: frequency up, time to the right.

    Samples are placed by their index in the stream (AudioChunk.first_sample_index), so that a gap
    shows as silence and the clock (real or simulated) does not matter. One column per `window`
    samples (46 ms at 44.1 kHz, Hann-windowed, aligned to multiples of `window` in the stream), rows
    of ROW_BINS bins up to `max_hz` (the friction band reaches 12 kHz); levels in dB, colour-mapped
    (viridis) from the strip's quietest 5 % (at most `floor_db` lower) to its loudest 0.5 %, so
    that a motor tone's few bins do not set the scale.

    Cheap at any chunk rate: the samples go into a ring (nothing is shifted), and `image()` computes
    only the columns written since the last image, keeping the others' levels.
    """

    def __init__(self, sample_rate: int, seconds: float = 10.0, window: int = 2048, max_hz: float = 12000.0):
        self.sample_rate, self.window = int(sample_rate), int(window)
        self.length = int(round(seconds * sample_rate))
        self.columns = -(-self.length // self.window)  # the image's width: every column the strip reaches
        self._ring = np.zeros((self.columns + 1) * self.window, dtype=np.float32)  # one column spare: the oldest whole
        self.end_index = 0  # stream index one past the newest sample held
        bins = int(np.searchsorted(np.fft.rfftfreq(self.window, 1.0 / sample_rate), max_hz))
        self.bins = bins - bins % ROW_BINS
        self._taper = np.hanning(self.window + 1)[:-1].astype(np.float32)  # periodic Hann, as scipy's stft
        self._taper_gain = float(self._taper.sum())
        self._levels = np.zeros((self.bins // ROW_BINS, self.columns + 1))  # dB per row, by column mod (columns + 1)
        self._level_of = np.full(self.columns + 1, -1, dtype=np.int64)  # the stream column each slot holds
        self._dirty: set[int] = set()  # stream columns written since their levels were computed
        self.floor_db = 60.0
        self._colours = (colormaps["viridis"](np.linspace(0.0, 1.0, 256))[:, :3] * 255).astype(np.uint8)

    def _write(self, first: int, samples: np.ndarray) -> None:
        """Samples of stream indices [first, first + len) into the ring (len at most the ring's)."""
        if len(samples) == 0:
            return
        start = first % len(self._ring)
        head = min(len(samples), len(self._ring) - start)
        self._ring[start : start + head] = samples[:head]
        self._ring[: len(samples) - head] = samples[head:]
        self._dirty.update(range(first // self.window, (first + len(samples) - 1) // self.window + 1))

    def add(self, first_sample_index: int, samples: ArrayLike) -> None:
        """Samples of the stream from `first_sample_index` on (a later index than the newest leaves a gap)."""
        samples = np.asarray(samples, dtype=np.float32).ravel()
        end = first_sample_index + len(samples)
        oldest = self.end_index - self.length
        if end <= oldest:
            return  # older than the strip
        if end > self.end_index:  # the strip moves on: what it now covers and no chunk filled is silence,
            # up to the end of the newest column (the ring holds older samples there)
            silent_from = max(self.end_index, end - len(self._ring) + self.window)
            silent_to = -(-end // self.window) * self.window
            self._write(silent_from, np.zeros(silent_to - silent_from, dtype=np.float32))
            self.end_index = end
        keep = max(0, self.end_index - len(self._ring) - first_sample_index)
        self._write(first_sample_index + keep, samples[keep:])

    @property
    def _first_column(self) -> int:
        return (self.end_index - 1) // self.window - self.columns + 1

    def column_of(self, sample_index: int) -> float | None:
        """The image column of a stream sample (None outside the strip)."""
        if not self.end_index - self.length <= sample_index < self.end_index:
            return None
        return sample_index / self.window - self._first_column

    def _column_levels(self, column: int) -> np.ndarray:
        slot = column % (self.columns + 1)
        if self._level_of[slot] != column or column in self._dirty:
            start = (column * self.window) % len(self._ring)
            spectrum = np.fft.rfft(self._ring[start : start + self.window] * self._taper)[: self.bins]
            power = (np.abs(spectrum) / self._taper_gain) ** 2
            self._levels[:, slot] = 10.0 * np.log10(power.reshape(-1, ROW_BINS).mean(axis=1) + 1e-20)
            self._level_of[slot] = column
            self._dirty.discard(column)
        return self._levels[:, slot]

    def levels(self) -> np.ndarray:
        """(rows, columns) dB, the lowest frequency in row 0, the newest column last."""
        first = self._first_column
        level = np.stack([self._column_levels(c) for c in range(first, first + self.columns)], axis=1)
        self._dirty = {c for c in self._dirty if c >= first}  # columns gone from the strip are forgotten
        return level

    def image(self) -> np.ndarray:
        """(rows, columns, 3) uint8 RGB, lowest frequency at the bottom row."""
        level = self.levels()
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
