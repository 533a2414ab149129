"""Friction models from outside the planner, checked before the planner may plan with them.

Any process on the ROS graph can publish on /friction_model, so nothing a message carries is
trusted: a model that would let the planner move faster than the Coulomb cone allows, a file
that blocks or floods the reader, or an endless stream of models is refused with the reason
(ModelRefused), and the models already taken stay in force.

- alpha is a reduction of the measured friction: it must lie in (0, 1] everywhere. A sampled
  curve is checked at its samples (friction.SampledFrictionScale: its PCHIP interpolant stays
  between them), trained weights on ALPHA_CHECK_SPEEDS, a grid up to a speed no tray on a
  UR5e reaches.
- Weights are read only from a regular file under the models directory (the trainer's
  `<data_dir>/models`): the path is resolved (symlinks included) and must stay inside it, the
  file is opened non-blocking (a FIFO or device never blocks the reader; it is refused
  unread), checked again on the open descriptor, and read to at most MAX_WEIGHTS_BYTES.
  The bytes read are the bytes loaded, through an anonymous in-memory file.
- FrictionModelTable keeps the latest model of at most MAX_MODELS names: memory stays flat
  however many models arrive.
"""

from __future__ import annotations

import collections
import os
import stat
import threading
from pathlib import Path

import numpy as np

from tray_transport.physics.friction import SIM_TRUTH_NAME, FrictionModel, FrictionScale

MAX_WEIGHTS_BYTES = 4 * 1024 * 1024  # a saved alpha MLP (32 hidden units) is about 10 KB
MAX_MODELS = 8  # names kept (a 4096-point curve holds 0.36 MB); a new name beyond them drops the oldest
ALPHA_CHECK_SPEEDS = np.linspace(0.0, 25.0, 2501)  # m/s: 6 joints at pi rad/s, 1.3 m from their axes, stay below


class ModelRefused(ValueError):
    """A friction model the planner must not take; the message says why."""


def check_alpha(alpha: FrictionScale, speeds: np.ndarray = ALPHA_CHECK_SPEEDS) -> None:
    """ModelRefused unless alpha(speed) is in (0, 1] and finite, with a finite slope, at every speed (m/s)."""
    try:
        values, slopes = (np.asarray(x, dtype=float) for x in alpha(speeds))
    except Exception as error:  # a model that cannot even be evaluated is refused, whatever it raised
        raise ModelRefused(f"alpha cannot be evaluated: {error}") from None
    if values.shape != speeds.shape or slopes.shape != speeds.shape:
        raise ModelRefused(f"alpha returned shapes {values.shape} and {slopes.shape} for {speeds.shape} speeds")
    bad = ~(np.isfinite(values) & (values > 0.0) & (values <= 1.0) & np.isfinite(slopes))
    if np.any(bad):
        worst = int(np.argmax(bad))
        raise ModelRefused(
            f"alpha must be finite and in (0, 1] (a reduction of the measured friction) at every speed from "
            f"{speeds[0]:g} to {speeds[-1]:g} m/s: alpha = {values[worst]:.6g}, slope {slopes[worst]:.6g} "
            f"at {speeds[worst]:.4g} m/s"
        )


def read_weights(path: str, models_dir: str | os.PathLike, max_bytes: int = MAX_WEIGHTS_BYTES) -> bytes:
    """The bytes of the weights file `path` (absolute), which must be a regular file under `models_dir`.

    Never blocks on a FIFO or device and never reads more than max_bytes + 1 bytes;
    ModelRefused says why a file is refused.
    """
    if not path or "\0" in path:
        raise ModelRefused(f"weights path {path!r} is empty or holds a NUL byte")
    if not os.path.isabs(path):
        raise ModelRefused(f"weights path {path!r} is not absolute")
    root = os.path.realpath(models_dir)
    resolved = os.path.realpath(path)
    if os.path.commonpath([root, resolved]) != root or resolved == root:
        raise ModelRefused(
            f"weights path {path} (resolved: {resolved}) is not a file under the models directory {root}"
        )
    try:
        before = os.stat(resolved)
    except OSError as error:
        raise ModelRefused(f"weights file {resolved}: {error.strerror}") from None
    _check_file(resolved, before, max_bytes)
    try:
        # O_NONBLOCK: a FIFO swapped in since the stat opens without waiting for a writer.
        # O_NOFOLLOW: so does a symlink swapped in for the resolved name.
        descriptor = os.open(resolved, os.O_RDONLY | os.O_NONBLOCK | os.O_NOFOLLOW | os.O_CLOEXEC)
    except OSError as error:
        raise ModelRefused(f"weights file {resolved}: {error.strerror}") from None
    try:
        opened = os.fstat(descriptor)
        _check_file(resolved, opened, max_bytes)
        if (opened.st_dev, opened.st_ino) != (before.st_dev, before.st_ino):
            raise ModelRefused(f"weights file {resolved} was replaced while it was opened")
        chunks, size = [], 0
        while size <= max_bytes:
            chunk = os.read(descriptor, min(1 << 20, max_bytes + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except BlockingIOError:
        raise ModelRefused(f"weights file {resolved} would block") from None
    finally:
        os.close(descriptor)
    if size > max_bytes:
        raise ModelRefused(f"weights file {resolved} grew past {max_bytes} bytes while it was read")
    return b"".join(chunks)


def _check_file(path: str, info: os.stat_result, max_bytes: int) -> None:
    if not stat.S_ISREG(info.st_mode):
        raise ModelRefused(f"weights file {path} is not a regular file")
    if info.st_size > max_bytes:
        raise ModelRefused(f"weights file {path} has {info.st_size} bytes; at most {max_bytes} are read")


def load_weights(path: str, models_dir: str | os.PathLike, max_bytes: int = MAX_WEIGHTS_BYTES):
    """The trained alpha (learning.ExportedAlpha) saved at `path`, checked; ModelRefused if not taken.

    read_weights' bytes are handed to learning.load_alpha through an anonymous in-memory file,
    so what was checked is what is loaded. Slow (the first call imports torch): call it off the
    thread that serves the model topic.
    """
    from tray_transport.learning.alpha_model import load_alpha

    content = read_weights(path, models_dir, max_bytes)
    memory = os.memfd_create("friction_model", os.MFD_CLOEXEC)
    try:
        os.write(memory, content)
        try:
            alpha = load_alpha(f"/proc/self/fd/{memory}").exported()
        except ValueError as error:
            raise ModelRefused(str(error).replace(f"/proc/self/fd/{memory}", path)) from None
    finally:
        os.close(memory)
    check_alpha(alpha)
    return alpha


class FrictionModelTable:
    """The friction models taken, by name, and the current one ('learned'); thread-safe.

    Models are offered with the sequence number of the message that brought them (its
    arrival order): a model loaded in the background is not taken if a later message of
    the same name was taken first, and it becomes current only if no later message did.
    Only the latest model of each name is kept, for at most `max_models` names: a new name
    beyond them drops the name whose model arrived longest ago (never the current one).
    The simulator's own law (SIM_TRUTH_NAME) is taken by name only, never as the current model:
    a request for 'learned' gets a model learned from the cell, not the oracle that happened to
    arrive last.
    """

    def __init__(self, max_models: int = MAX_MODELS):
        if max_models < 1:
            raise ValueError("a friction model table holds at least one model")
        self.max_models = max_models
        self._lock = threading.Lock()
        self._models: collections.OrderedDict[str, tuple[int, FrictionModel]] = collections.OrderedDict()
        self._current: tuple[int, str] | None = None
        self.dropped: list[str] = []  # names dropped to make room, oldest first (the last MAX_MODELS)

    def offer(self, sequence: int, model: FrictionModel) -> bool:
        """Take `model` (brought by message number `sequence`) unless a later one of its name is held."""
        with self._lock:
            held = self._models.get(model.name)
            if held is not None and held[0] > sequence:
                return False
            self._models[model.name] = (sequence, model)
            self._models = collections.OrderedDict(sorted(self._models.items(), key=lambda item: item[1][0]))
            if model.name != SIM_TRUTH_NAME and (self._current is None or sequence > self._current[0]):
                self._current = (sequence, model.name)
            while len(self._models) > self.max_models:
                current = self._current[1] if self._current else None
                oldest = next(name for name in self._models if name != current)
                del self._models[oldest]
                self.dropped = (self.dropped + [oldest])[-self.max_models :]
            return True

    def snapshot(self) -> tuple[dict[str, FrictionModel], str | None]:
        """(models by name, the current model's name or None)."""
        with self._lock:
            models = {name: model for name, (_, model) in self._models.items()}
            return models, (self._current[1] if self._current else None)

    def __len__(self) -> int:
        with self._lock:
            return len(self._models)


def default_models_dir() -> Path:
    """The trainer's default `<data_dir>/models` (config/trainer.yaml: data_dir ~/.ros/tray_transport)."""
    return Path.home() / ".ros" / "tray_transport" / "models"
