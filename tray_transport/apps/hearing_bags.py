"""`tray-transport calibrate` and `tray-transport detect`: the slip detector over recorded bags.

Bags are the collector's layout (`tray-transport collect`, tray_transport/data/recording.py):
`/audio/contact_mic` (AudioChunk), `/joint_states` and the executed
`/scaled_joint_trajectory_controller/joint_trajectory`, whose header stamp is the motion start.
The executed motion is the JTC's from the arm's state at that stamp (the nearest joint state at
or before it; model.trajectory.executed_motion), t = 0 at the motion start.

- calibrate: object-free bags of any motions -> the motion background model, normalisation and
  threshold (hearing.motion_calibration), written atomically to DIR/slip_calibration.npz;
- detect: each bag scored with that calibration by the streaming detector the node runs
  (hearing.slip_detector, fed in chunks of 1024 frames), one JSON object per bag on stdout:
  {"bag", "onset_s" (s after the motion start, or null), "alpha", "speed" (m/s, the object's
  centroid), "confidence" (0-1), "object", "demand_ratios"} or {"bag", "error"}.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from pathlib import Path

import numpy as np

from tray_transport.data.collection import load_recorded_trial
from tray_transport.data.recording import read_bag
from tray_transport.hearing.motion_calibration import (
    CALIBRATION_FILE,
    LEAD_S,
    TAIL_S,
    Calibration,
    CalibrationError,
    calibrate,
    calibration_execution,
)
from tray_transport.hearing.motion_state import bin_times, motion_states
from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import TrayRobot
from tray_transport.model.trajectory import JointTrajectoryData, TrajectoryRejected, executed_motion
from tray_transport.ros.conversions import trajectory_from_msg

CHUNK_FRAMES = 1024


@dataclasses.dataclass
class RecordedExecution:
    """One bag's execution: the executed motion (t = 0 at its start) and its audio."""

    executed: JointTrajectoryData  # columns in the robot's joint order
    audio: np.ndarray  # float samples, first channel
    audio_start: float  # s, time of audio[0] from the motion start
    sample_rate: int  # Hz


def read_execution(bag: Path, robot: TrayRobot) -> RecordedExecution:
    """The execution recorded in `bag`; ValueError (or TrajectoryRejected) says what is missing."""
    trajectory, start_ns, states = None, None, []
    for _, _, msg in read_bag(bag):
        kind = type(msg).__name__
        if kind.endswith("__JointTrajectory") and trajectory is None:
            trajectory = msg
            start_ns = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        elif kind.endswith("__JointState"):
            states.append((msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec, msg))
    if trajectory is None or not states:
        raise ValueError(f"{bag} holds no executed trajectory or no joint states")
    before = [item for item in states if item[0] <= start_ns] or states[:1]
    _, state = max(before, key=lambda item: item[0])
    position = dict(zip(state.name, state.position))
    missing = [name for name in robot.joint_names if name not in position]
    if missing:
        raise ValueError(f"{bag}: the joint states name no {', '.join(missing)}")
    planned = trajectory_from_msg(trajectory).reordered(robot.joint_names)
    executed = executed_motion(planned, 0.0, [position[name] for name in robot.joint_names])
    recorded = load_recorded_trial(bag)
    return RecordedExecution(
        executed, np.asarray(recorded.audio, dtype=float), recorded.audio_start, recorded.sample_rate
    )


def calibrate_bags(bags: list[Path], out_dir: Path, robot: TrayRobot) -> tuple[Path, dict]:
    """Calibrate on object-free bags; returns the calibration file and its summary."""
    executions = []
    for bag in bags:
        recorded = read_execution(bag, robot)
        executions.append(
            calibration_execution(robot, recorded.executed, recorded.audio, recorded.audio_start, recorded.sample_rate)
        )
    calibration = calibrate(executions)
    return calibration.save(Path(out_dir) / CALIBRATION_FILE), calibration.summary


def detect_bag(calibration: Calibration, bag: Path, robot: TrayRobot, objects: list[TransportedObject]) -> dict:
    """The first slide heard in `bag` (see the module docstring for the fields)."""
    recorded = read_execution(bag, robot)
    times = bin_times(recorded.executed.duration, LEAD_S, TAIL_S, calibration.layout.bin_s)
    states = motion_states(robot, recorded.executed, times, objects)
    motion_start_index = int(round(-recorded.audio_start * recorded.sample_rate))
    detector = calibration.detector(states, recorded.sample_rate, motion_start_index)
    for begin in range(0, len(recorded.audio), CHUNK_FRAMES):
        if detector.feed(begin, recorded.audio[begin : begin + CHUNK_FRAMES]) is not None or detector.done:
            break
    event = detector.event or detector.finish()
    if event is None:
        return {"bag": str(bag), "onset_s": None, "alpha": None, "speed": None, "confidence": None}
    return {
        "bag": str(bag),
        "onset_s": round(event.onset_s, 4),
        "alpha": _finite(event.alpha),
        "speed": round(event.speed, 4),
        "confidence": round(event.confidence, 3),
        "object": event.object_name,
        "demand_ratios": {name: _finite(r) for name, r in event.demand_ratios.items()},
    }


def _finite(value: float) -> float | None:
    """JSON has no infinity: a lifted object's ratio (+inf) is written as null."""
    return round(float(value), 4) if math.isfinite(value) else None


def run_calibrate(args) -> int:
    robot = TrayRobot()
    try:
        path, summary = calibrate_bags([Path(b) for b in args.bags], Path(args.out), robot)
    except (CalibrationError, ValueError, FileNotFoundError, TrajectoryRejected) as error:
        print(f"calibrate: {error}", file=sys.stderr)
        return 1
    keys = ("executions", "motions", "motion_s", "sample_rates", "band_cv_rms_db")
    print(json.dumps({"calibration": str(path), **{k: summary[k] for k in keys}}))
    return 0


def run_detect(args) -> int:
    robot = TrayRobot()
    try:
        calibration = Calibration.load(Path(args.calibration) / CALIBRATION_FILE)
    except CalibrationError as error:
        print(f"detect: {error}", file=sys.stderr)
        return 1
    objects = [TransportedObject(args.object_name, tuple(args.centroid), args.mu_s)]
    failed = 0
    for bag in args.bags:
        try:
            line = detect_bag(calibration, Path(bag), robot, objects)
        except (ValueError, FileNotFoundError, TrajectoryRejected) as error:
            line, failed = {"bag": str(bag), "error": str(error)}, failed + 1
        print(json.dumps(line), flush=True)
    return 1 if failed else 0
