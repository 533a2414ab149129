"""Per-trajectory noise references: object-free executions of one trajectory, and what is built from them.

A rehearsed trajectory (identified by its joint names and points, `trajectory_key`) is run without
objects a few times; each execution's audio, aligned so that sample 0 is the motion start, is a
`CalibrationExecution`. From three or more, `build_reference` makes a `TrajectoryReference`: the
per-(time, frequency) noise profile of the executions (tray_transport.hearing.onset.NoiseProfile)
and a leave-one-out threshold (each execution scored against the profile of the others; the
largest score before the planned peak speed, plus a margin). `ReferenceStore` keeps both on disk,
each file written whole under a temporary name and renamed, so a crash never leaves a torn one:
`<root>/<key>.npz` for references, `<root>/calibration/<key>_<n>.npz` for executions not yet
built into a reference (a calibration interrupted by a crash goes on where it stopped).

Times are seconds from the motion start; audio is mono float32.
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import os
import zipfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from tray_transport.hearing.onset import NoiseProfile, OnsetDetector, band_score
from tray_transport.hearing.spectrogram import binned_spectrogram

MIN_CALIBRATION_EXECUTIONS = 3  # the leave-one-out threshold needs two executions besides the one scored
UNREADABLE = (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile)  # what a damaged .npz raises


def trajectory_key(
    joint_names: Sequence[str], positions: Sequence[Sequence[float]], times_from_start: Sequence[tuple[int, int]]
) -> str:
    """Identifies a trajectory by its joint names and points, not its stamp.

    positions: each point's joint positions (rad); times_from_start: each point's (sec, nanosec),
    as builtin_interfaces/Duration holds them.
    """
    digest = hashlib.sha1()
    digest.update(",".join(joint_names).encode())
    for point, (seconds, nanoseconds) in zip(positions, times_from_start):
        digest.update(np.asarray(list(point) + [seconds, nanoseconds]).tobytes())
    return digest.hexdigest()[:16]


def align_to_motion(chunks: Sequence[tuple[int, np.ndarray]], motion_index: int) -> np.ndarray:
    """The audio of consecutive chunks (first sample index, samples) from the motion's first sample on.

    Audio before the motion start is dropped; a motion that started before the first chunk is
    padded with silence, so sample 0 of the result is always the motion start.
    """
    audio = np.concatenate([samples for _, samples in chunks]).astype(np.float32)
    offset = motion_index - chunks[0][0]
    return audio[offset:] if offset >= 0 else np.concatenate([np.zeros(-offset, np.float32), audio])


@dataclasses.dataclass(frozen=True)
class CalibrationExecution:
    """One object-free execution: audio from the motion start, its rate, the listening bins."""

    audio: np.ndarray  # mono float32, sample 0 = motion start
    sample_rate: int  # Hz
    bin_times: np.ndarray  # s from the motion start: the time bins listened to
    until: float  # s: onsets are looked for before this time (the planned peak speed)


@dataclasses.dataclass(frozen=True)
class TrajectoryReference:
    """What a trajectory's executions are scored against: its onset detector and the time onsets end."""

    detector: OnsetDetector
    until: float  # s from the motion start


class BuildOutcome(enum.Enum):
    BUILT = "built"
    TOO_FEW_EXECUTIONS = "too few executions"


@dataclasses.dataclass(frozen=True)
class BuildResult:
    """How building one trajectory's reference ended; `reference` is None unless BUILT."""

    key: str
    outcome: BuildOutcome
    executions: int
    threshold: float | None = None
    reference: TrajectoryReference | None = None

    @property
    def message(self) -> str:
        if self.outcome is BuildOutcome.BUILT:
            return f"{self.key}: {self.executions} executions, threshold {self.threshold:.2f}"
        return f"{self.key}: {self.executions} object-free executions, {MIN_CALIBRATION_EXECUTIONS} or more needed"


def build_reference(key: str, executions: Sequence[CalibrationExecution], margin: float) -> BuildResult:
    """The noise profile of `executions` and their leave-one-out threshold plus `margin` (z).

    The executions are of one trajectory, so they share rate, bins and `until` (the last one's are used).
    """
    if len(executions) < MIN_CALIBRATION_EXECUTIONS:
        return BuildResult(key, BuildOutcome.TOO_FEW_EXECUTIONS, len(executions))
    last = executions[-1]
    bins = last.bin_times
    spectrograms = [binned_spectrogram(e.audio, last.sample_rate, 0.0, bins) for e in executions]
    scores = []
    for i, spectrogram in enumerate(spectrograms):
        others = NoiseProfile.from_spectrograms(spectrograms[:i] + spectrograms[i + 1 :])
        scores.append(band_score(others.zscore(spectrogram), spectrogram)[bins <= last.until].max())
    profile = NoiseProfile.from_spectrograms(spectrograms)
    threshold = float(max(scores)) + margin
    detector = OnsetDetector("profile", bins, last.sample_rate, profile, threshold)
    return BuildResult(key, BuildOutcome.BUILT, len(executions), threshold, TrajectoryReference(detector, last.until))


def write_npz_atomically(path: Path, **arrays) -> None:
    """`path` appears whole or not at all (written to a temporary name, synced, renamed)."""
    temporary = path.with_name(path.name + ".tmp")
    with open(temporary, "wb") as stream:
        np.savez(stream, **arrays)
        stream.flush()
        os.fsync(stream.fileno())
    temporary.replace(path)


class ReferenceStore:
    """The references and pending calibration executions under one folder (made if missing)."""

    def __init__(self, root: Path):
        self.root = Path(root)
        self.calibration_dir = self.root / "calibration"
        self.calibration_dir.mkdir(parents=True, exist_ok=True)

    def load_references(self) -> tuple[dict[str, TrajectoryReference], list[str]]:
        """Every readable reference by key, and a message for each file that could not be read."""
        references, skipped = {}, []
        for path in sorted(self.root.glob("*.npz")):
            try:
                with np.load(path) as data:
                    profile = NoiseProfile(data["mean"], data["spread"])
                    detector = OnsetDetector(
                        "profile", data["bin_times"], int(data["sample_rate"]), profile, float(data["threshold"])
                    )
                    references[path.stem] = TrajectoryReference(detector, float(data["until"]))
            except UNREADABLE as error:
                skipped.append(f"skipping noise reference {path}: {error}")
        return references, skipped

    def save_reference(self, result: BuildResult, margin: float) -> None:
        """Stores a BUILT result as `<key>.npz`."""
        reference = result.reference
        detector = reference.detector
        write_npz_atomically(
            self.root / f"{result.key}.npz",
            bin_times=detector.bin_times,
            sample_rate=detector.sample_rate,
            mean=detector.profile.mean,
            spread=detector.profile.spread,
            threshold=detector.threshold,
            until=reference.until,
            margin=margin,
            trials=result.executions,
        )

    def add_execution(self, key: str, execution: CalibrationExecution) -> Path:
        """Stores one calibration execution of trajectory `key` as the next `<key>_<n>.npz`."""
        n = len(list(self.calibration_dir.glob(f"{key}_*.npz")))
        path = self.calibration_dir / f"{key}_{n}.npz"
        write_npz_atomically(
            path,
            audio=execution.audio.astype(np.float32),
            sample_rate=execution.sample_rate,
            bin_times=execution.bin_times,
            until=execution.until,
        )
        return path

    def pending_executions(self) -> dict[str, list[Path]]:
        """Calibration executions on disk not yet built into a reference, by trajectory key."""
        stored: dict[str, list[Path]] = {}
        for path in sorted(self.calibration_dir.glob("*.npz")):
            stored.setdefault(path.stem.rsplit("_", 1)[0], []).append(path)
        return stored

    @staticmethod
    def read_execution(path: Path) -> CalibrationExecution:
        with np.load(path) as data:
            return CalibrationExecution(
                data["audio"], int(data["sample_rate"]), data["bin_times"], float(data["until"])
            )

    def build_pending(self, margin: float) -> list[BuildResult]:
        """Builds and stores a reference from each trajectory's pending executions.

        The executions of a built reference are removed; those of a trajectory with too few
        stay for the next calibration.
        """
        results = []
        for key, paths in self.pending_executions().items():
            result = build_reference(key, [self.read_execution(p) for p in paths], margin)
            if result.outcome is BuildOutcome.BUILT:
                self.save_reference(result, margin)
                for path in paths:
                    path.unlink()
            results.append(result)
        return results
