"""Object-free executions of any motions kept for the motion calibration, and the calibration built from them.

The slip detector node keeps every object-free execution it hears while calibrating twice: for
the per-trajectory reference of its trajectory (hearing.calibration.ReferenceStore, which removes
them once that reference is built) and here, for the motion model
(hearing.motion_calibration), which is built from every execution kept, of every calibration
so far (the newest `max_executions`; older ones are removed as new ones come): more motions
heard object-free make a model that predicts more motions. To start afresh, remove
`<root>/motion_calibration/`.

Layout under `root`: `motion_calibration/<motion>_<n>.npz` per execution (the executed motion,
t = 0 at its start, columns in the robot's joint order; its audio, mono float32, audio[0] at
`audio_start` s from the motion start, which is negative: the arm at rest is heard first), and
`slip_calibration.npz` (motion_calibration.CALIBRATION_FILE), the calibration. Every file is
written whole under a temporary name and renamed: a crash never leaves a torn one.
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import multiprocessing.pool
import os
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from tray_transport.hearing.calibration import UNREADABLE, write_npz_atomically
from tray_transport.hearing.motion_calibration import (
    CALIBRATION_FILE,
    Calibration,
    CalibrationError,
    calibrate,
    calibration_execution,
)
from tray_transport.model.description import RobotConfig
from tray_transport.model.robot import TrayRobot
from tray_transport.model.trajectory import JointTrajectoryData
from tray_transport.resources import DEFAULT_ROBOT_CONFIG

EXECUTIONS_FOLDER = "motion_calibration"
WORKER_NICENESS = 10
MIN_EXECUTIONS = 4  # motion_calibration.calibrate's least
MIN_MOTIONS = 2
DEFAULT_MAX_EXECUTIONS = 400  # ~9 min of object-free motion


@dataclasses.dataclass(frozen=True)
class StoredExecution:
    """One object-free execution as kept: its motion's group, the executed motion and its audio."""

    motion: str  # the motion's identity (executions of one motion are one group in cross-validation)
    executed: JointTrajectoryData  # t = 0 at the motion start
    audio: np.ndarray  # mono float32
    audio_start: float  # s from the motion start of audio[0]
    sample_rate: int  # Hz


@dataclasses.dataclass(frozen=True)
class BuiltCalibration:
    """What building the motion calibration made: the calibration, what was skipped, how long it took."""

    calibration: Calibration
    path: Path
    skipped: list[str]  # a message per unreadable execution file
    seconds: float  # s of wall time the build took

    @property
    def message(self) -> str:
        summary = self.calibration.summary
        return (
            f"motion calibration of {summary['executions']} executions of {summary['motions']} motions "
            f"({summary['motion_s']:.1f} s of motion) built in {self.seconds:.1f} s, written to {self.path}"
        )


def _optional(array: np.ndarray | None) -> np.ndarray:
    return np.zeros((0,)) if array is None else np.asarray(array, dtype=float)


def _read_optional(array: np.ndarray) -> np.ndarray | None:
    return None if array.size == 0 else np.asarray(array, dtype=float)


class MotionExecutionStore:
    """The motion calibration's executions and its file under one folder (made if missing)."""

    def __init__(self, root: Path, max_executions: int = DEFAULT_MAX_EXECUTIONS):
        """max_executions: the newest kept; older ones are removed as new ones come (disk and build time stay
        bounded; the benchmark's figures level off well below this many, docs/hearing.md)."""
        if max_executions < MIN_EXECUTIONS:
            raise ValueError(f"max_executions must be at least {MIN_EXECUTIONS}, got {max_executions}")
        self.root = Path(root)
        self.folder = self.root / EXECUTIONS_FOLDER
        self.folder.mkdir(parents=True, exist_ok=True)
        self.calibration_path = self.root / CALIBRATION_FILE
        self.max_executions = int(max_executions)

    def add(self, execution: StoredExecution) -> Path:
        """Keeps one object-free execution as the next `<motion>_<n>.npz`, then removes the oldest beyond
        max_executions."""
        taken = [p.stem.rsplit("_", 1)[1] for p in self.folder.glob(f"{execution.motion}_*.npz")]
        n = max((int(k) for k in taken if k.isdigit()), default=-1) + 1
        path = self.folder / f"{execution.motion}_{n}.npz"
        executed = execution.executed
        write_npz_atomically(
            path,
            joint_names=np.array(executed.joint_names),
            times=np.asarray(executed.times, dtype=float),
            positions=np.asarray(executed.positions, dtype=float),
            velocities=_optional(executed.velocities),
            accelerations=_optional(executed.accelerations),
            audio=np.asarray(execution.audio, dtype=np.float32),
            audio_start=float(execution.audio_start),
            sample_rate=int(execution.sample_rate),
        )
        self._prune()
        return path

    def _prune(self) -> None:
        """Removes the oldest executions (by the time they were written) beyond max_executions."""
        paths = self.paths()
        if len(paths) <= self.max_executions:
            return
        by_age = sorted(paths, key=lambda p: (p.stat().st_mtime_ns, p.name))
        for old in by_age[: len(paths) - self.max_executions]:
            old.unlink(missing_ok=True)

    def paths(self) -> list[Path]:
        """The kept executions' files, in name order."""
        return sorted(self.folder.glob("*.npz"))

    def counts(self) -> tuple[int, int]:
        """How many executions are kept, and of how many motions."""
        paths = self.paths()
        return len(paths), len({p.stem.rsplit("_", 1)[0] for p in paths})

    @staticmethod
    def enough(executions: int, motions: int) -> bool:
        """Whether that many executions of that many motions can make a calibration."""
        return executions >= MIN_EXECUTIONS and motions >= MIN_MOTIONS

    @staticmethod
    def too_few(executions: int, motions: int) -> str:
        return (
            f"{executions} object-free executions of {motions} motions kept; it needs at least "
            f"{MIN_EXECUTIONS} executions of {MIN_MOTIONS} or more motions"
        )

    @staticmethod
    def read(path: Path) -> StoredExecution:
        """One kept execution; raises what numpy raises for a damaged file (calibration.UNREADABLE)."""
        with np.load(path, allow_pickle=False) as data:
            executed = JointTrajectoryData(
                tuple(str(name) for name in data["joint_names"]),
                np.asarray(data["times"], dtype=float),
                np.asarray(data["positions"], dtype=float),
                _read_optional(data["velocities"]),
                _read_optional(data["accelerations"]),
            )
            return StoredExecution(
                Path(path).stem.rsplit("_", 1)[0],
                executed,
                np.asarray(data["audio"], dtype=np.float32),
                float(data["audio_start"]),
                int(data["sample_rate"]),
            )

    def build(self, robot: TrayRobot) -> BuiltCalibration:
        """The motion calibration from every kept execution, written atomically to `calibration_path`.

        CalibrationError (the file left as it was) when there are too few executions or motions.
        """
        began = time.monotonic()
        executions, skipped = [], []
        for path in self.paths():
            try:
                stored = self.read(path)
            except UNREADABLE as error:
                skipped.append(f"skipping calibration execution {path}: {error}")
                continue
            execution = calibration_execution(
                robot, stored.executed, stored.audio, stored.audio_start, stored.sample_rate
            )
            executions.append(dataclasses.replace(execution, motion=stored.motion))
        calibration = calibrate(executions)
        path = calibration.save(self.calibration_path)
        return BuiltCalibration(calibration, path, skipped, time.monotonic() - began)

    def load(self) -> Calibration | None:
        """The calibration on disk, None where there is none; CalibrationError for a file that cannot be used."""
        if not self.calibration_path.exists():
            return None
        return Calibration.load(self.calibration_path)


def build_in_worker(root: str, robot_config: str = "") -> tuple[str, list[str]]:
    """For a worker process (the node's executor keeps the GIL to itself): builds and writes the
    calibration of the executions under `root` with the robot of `robot_config` (empty: the package's);
    returns (BuiltCalibration.message, its skipped). Raises CalibrationError as `build` does. It runs
    `WORKER_NICENESS` below its parent: on a busy machine it waits, the hearing does not."""
    try:
        os.nice(WORKER_NICENESS)  # below the real-time work of the machine: hearing, the driver
    except OSError:
        pass
    robot = TrayRobot(RobotConfig.load(robot_config or DEFAULT_ROBOT_CONFIG))
    built = MotionExecutionStore(Path(root)).build(robot)
    return built.message, built.skipped


class BackgroundBuild:
    """Builds the motion calibration in one worker process (`build_in_worker`), one build at a time: a
    request while one runs makes one more after it, of every execution kept by then. `on_built`
    (calibration or None, message, skipped files' messages) is called in the pool's result thread.
    `shutdown` terminates a build under way at once (its file is written whole or not at all), so a
    node stopped mid-build exits without waiting for it."""

    def __init__(
        self,
        store: MotionExecutionStore,
        robot_config: str,
        on_built: Callable[[Calibration | None, str, list[str]], None],
    ):
        self.store, self.robot_config, self.on_built = store, robot_config, on_built
        self._pool: multiprocessing.pool.Pool | None = None  # started when first needed
        self._lock = threading.Lock()
        self._building = False
        self._again = False
        self._closed = False

    @property
    def building(self) -> bool:
        with self._lock:
            return self._building

    def request(self) -> tuple[bool, str]:
        """Starts a build unless too few executions are kept; (whether one is under way, what was done)."""
        executions, motions = self.store.counts()
        if not self.store.enough(executions, motions):
            return False, f"motion calibration not built: {self.store.too_few(executions, motions)}"
        with self._lock:
            if self._closed:
                return False, "motion calibration not built: the node is shutting down"
            if self._building:
                self._again = True
                return True, "motion calibration: a build is under way; it is built again from every execution after"
            self._building = True
        self._submit()
        return True, (
            f"motion calibration of {executions} executions of {motions} motions being built "
            "(the log and /diagnostics' motion_calibration say when it is in use)"
        )

    def shutdown(self) -> None:
        """Stops the worker, abandoning a build under way; later requests build nothing."""
        with self._lock:
            self._closed, self._building, self._again = True, False, False
            pool, self._pool = self._pool, None
        if pool is not None:
            pool.terminate()

    def _submit(self) -> None:
        with self._lock:
            if self._closed:
                self._building = False
                return
            if self._pool is None:
                # "spawn": a fork would copy the caller's threads (DDS's) half-way.
                self._pool = multiprocessing.get_context("spawn").Pool(processes=1)
            pool = self._pool
        try:
            pool.apply_async(
                build_in_worker,
                (str(self.store.root), self.robot_config),
                callback=self._built,
                error_callback=self._failed,
            )
        except ValueError:  # terminated meanwhile
            with self._lock:
                self._building = False

    def _built(self, result: tuple[str, list[str]]) -> None:
        message, skipped = result
        try:
            calibration = self.store.load()
        except CalibrationError as error:
            calibration, message, skipped = None, f"motion calibration not built: {error}", []
        except Exception as error:  # noqa: BLE001 - raised here it would end the pool's result thread
            calibration, message, skipped = None, f"motion calibration failed: {type(error).__name__}: {error}", []
        self._finish(calibration, message, skipped)

    def _failed(self, error: BaseException) -> None:
        if isinstance(error, CalibrationError):
            message = f"motion calibration not built: {error}"
        else:
            message = f"motion calibration failed: {type(error).__name__}: {error}"
        self._finish(None, message, [])

    def _finish(self, calibration: Calibration | None, message: str, skipped: list[str]) -> None:
        with self._lock:
            if self._closed:
                return
        self.on_built(calibration, message, skipped)
        with self._lock:
            again, self._again = self._again, False
            self._building = again
        if again:
            self._submit()


__all__ = [
    "BackgroundBuild",
    "BuiltCalibration",
    "CalibrationError",
    "MotionExecutionStore",
    "StoredExecution",
    "build_in_worker",
]
