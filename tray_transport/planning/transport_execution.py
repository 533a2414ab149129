"""The rules of tray_transport_interfaces/action/ExecuteTransport, message-free (its node: transport_executor_node).

- `Outcome` and `Phase`: the action's OUTCOME_* and PHASE_* constants, same values;
- `check_goal`: what makes a goal OUTCOME_INVALID_GOAL before anything is planned;
- `start_mismatch`: whether the arm is at rest at the goal's start pose (else OUTCOME_START_MISMATCH);
- `fraction_done` and `slips_in_window`: the feedback's fraction and the slips that belong to an execution.

Units: m, rad, s, ns where named so; poses are 4x4 homogeneous matrices of the `tray` frame in
"base" or "base_link" (tray_transport.model.robot).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Iterable, Sequence

import numpy as np
from numpy.typing import ArrayLike

from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import FRAMES, TrayRobot, pose_in_base
from tray_transport.planning.request import MAX_DURATION, RequestError, check_objects


class Outcome(enum.IntEnum):
    SUCCEEDED = 0
    INVALID_GOAL = 1
    PLANNING_FAILED = 2
    START_MISMATCH = 3
    CONTROLLER_REJECTED = 4
    EXECUTION_ABORTED = 5
    CANCELED = 6
    TIMED_OUT = 7


class Phase(enum.IntEnum):
    PLANNING = 1
    STARTING = 2
    EXECUTING = 3
    SETTLING = 4


def check_goal(
    robot: TrayRobot,
    goal_frame: str,
    start_frame: str | None,
    objects: Sequence[TransportedObject],
    duration: float,
    max_planning_time: float,
) -> None:
    """RequestError (OUTCOME_INVALID_GOAL) for a goal the planner would refuse on its fields alone.

    start_frame None: the goal starts from the current state. Reachability and friction at the
    ends are the planner's to judge (OUTCOME_PLANNING_FAILED).
    """
    for what, frame in (("goal", goal_frame), ("start", start_frame)):
        if frame is not None and frame not in FRAMES:
            raise RequestError(f"unknown {what} frame '{frame[:40]}': use one of {FRAMES}")
    if not math.isfinite(duration) or not 0.0 <= duration <= MAX_DURATION:
        raise RequestError(f"duration must be in [0, {MAX_DURATION}] s (0: time-optimal), got {duration}")
    if not math.isfinite(max_planning_time) or max_planning_time < 0.0:
        raise RequestError(f"max_planning_time must be >= 0 s (0: the planner's), got {max_planning_time}")
    check_objects(list(objects), robot.tray_radius)


def start_mismatch(
    robot: TrayRobot,
    q: ArrayLike,
    qd: ArrayLike,
    start_pose: np.ndarray | None,
    start_frame: str,
    position_tolerance: float,
    angle_tolerance: float,
    velocity_tolerance: float,
) -> str | None:
    """Why the arm (joint positions q, rad; velocities qd, rad/s) is not at rest at `start_pose`, or None.

    start_pose None (start from the current state): only rest is required. Position: the tray
    frame's origin within position_tolerance (m); orientation: the rotation between the two
    within angle_tolerance (rad); rest: every |qd| within velocity_tolerance (rad/s).
    """
    speed = float(np.abs(np.asarray(qd, dtype=float)).max()) if len(qd) else 0.0
    if speed > velocity_tolerance:
        return (
            f"the arm is moving ({speed:.4f} rad/s at the fastest joint; at rest means <= {velocity_tolerance} rad/s)"
        )
    if start_pose is None:
        return None
    actual = robot.tray_pose(np.asarray(q, dtype=float), "base")
    wanted = pose_in_base(start_pose, start_frame)
    offset = float(np.linalg.norm(actual[:3, 3] - wanted[:3, 3]))
    cos_angle = (np.trace(actual[:3, :3].T @ wanted[:3, :3]) - 1.0) / 2.0
    angle = float(np.arccos(np.clip(cos_angle, -1.0, 1.0)))
    if offset > position_tolerance or angle > angle_tolerance:
        return (
            f"the tray is {offset * 1e3:.1f} mm and {math.degrees(angle):.2f} deg from the start pose "
            f"(tolerances {position_tolerance * 1e3:g} mm, {math.degrees(angle_tolerance):g} deg)"
        )
    return None


def fraction_done(now_ns: int, start_ns: int, duration: float) -> float:
    """The fraction of a trajectory of `duration` s starting at start_ns that is over at now_ns, in [0, 1]."""
    if duration <= 0.0:
        return 1.0 if now_ns >= start_ns else 0.0
    return min(1.0, max(0.0, (now_ns - start_ns) * 1e-9 / duration))


def slips_in_window(onsets: Iterable[tuple[int, object]], start_ns: int, end_ns: int) -> list:
    """The items whose onset (ns) lies in [start_ns, end_ns], in onset order."""
    return [item for onset, item in sorted(onsets, key=lambda pair: pair[0]) if start_ns <= onset <= end_ns]
