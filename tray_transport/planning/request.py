"""A transport request in plain types, checked, and turned into a planner problem.

Everything a /plan_transport caller can get wrong is caught here with a message that says
what was wrong: non-finite numbers, bad quaternions, unknown frames, unreachable poses,
implausible objects, unknown friction models, bad durations.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

import numpy as np
from numpy.typing import ArrayLike

from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import FRAMES, TrayRobot, UnreachablePose
from tray_transport.model.trajectory import JointTrajectoryData, TrajectoryRejected, sample
from tray_transport.physics.friction import FrictionModel, friction_margin
from tray_transport.planning.problem import TransportProblem

MAX_OBJECTS = 32  # each object adds 2 constraints per point; more is not a tray of objects
MAX_DURATION = 60.0  # s
# | |q| - 1 | allowed: a unit quaternion written with 4 decimals passes (its norm is off by up
# to 1e-4), one of norm 1.001 is refused; what passes is normalised.
QUATERNION_TOLERANCE = 1e-4


class RequestError(ValueError):
    """The request cannot be planned as given; the message says why."""


@dataclasses.dataclass
class TransportRequest:
    """start_pose None: start from the current joint state. Poses are 4x4 in `frame`.

    max_planning_time: s; 0 asks for the planner's default, which also caps it.
    """

    goal_pose: np.ndarray
    goal_frame: str
    objects: list[TransportedObject]
    friction_model: str
    duration: float = 0.0
    start_pose: np.ndarray | None = None
    start_frame: str = "base"
    max_planning_time: float = 0.0


def pose_from_position_quaternion(position: ArrayLike, quaternion_xyzw: ArrayLike, what: str) -> np.ndarray:
    """A 4x4 pose from a position (m) and quaternion (x, y, z, w); RequestError if malformed."""
    position = np.asarray(position, dtype=float)
    quaternion = np.asarray(quaternion_xyzw, dtype=float)
    if not np.all(np.isfinite(position)):
        raise RequestError(f"{what} position is not finite: {position.tolist()}")
    if not np.all(np.isfinite(quaternion)):
        raise RequestError(f"{what} orientation is not finite: {quaternion.tolist()}")
    largest = float(np.abs(quaternion).max())
    norm = largest * float(np.linalg.norm(quaternion / largest)) if largest > 0.0 else 0.0  # no overflow
    if abs(norm - 1.0) > QUATERNION_TOLERANCE:
        raise RequestError(
            f"{what} orientation quaternion has norm {norm:.6g}; it must be a unit quaternion "
            f"(| |q| - 1 | <= {QUATERNION_TOLERANCE:g})"
        )
    x, y, z, w = quaternion / norm
    pose = np.eye(4)
    pose[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    pose[:3, 3] = position
    return pose


def check_objects(objects: list[TransportedObject], tray_radius: float) -> None:
    if len(objects) > MAX_OBJECTS:
        raise RequestError(f"{len(objects)} objects requested; at most {MAX_OBJECTS} are supported")
    names = [o.name for o in objects]
    if len(set(names)) != len(names):
        raise RequestError(f"object names must be unique, got {names}")
    for obj in objects:
        centroid = np.asarray(obj.centroid, dtype=float)
        label = f"object '{obj.name}'"
        if not np.all(np.isfinite(centroid)):
            raise RequestError(f"{label}: centroid is not finite")
        if not (math.isfinite(obj.mu_s) and 0.0 < obj.mu_s <= 2.0):
            raise RequestError(f"{label}: mu_s must be in (0, 2], got {obj.mu_s}")
        if not (math.isfinite(obj.mass) and obj.mass > 0.0):
            raise RequestError(f"{label}: mass must be > 0 kg, got {obj.mass}")
        if math.hypot(centroid[0], centroid[1]) > tray_radius:
            raise RequestError(
                f"{label}: centroid ({centroid[0]:.3f}, {centroid[1]:.3f}) m is off the tray of radius "
                f"{tray_radius:.3f} m"
            )
        if not 0.0 <= centroid[2] <= 1.0:
            raise RequestError(f"{label}: centroid height must be in [0, 1] m above the tray, got {centroid[2]}")


def resolve_friction(name: str, learned: Mapping[str, FrictionModel], current: str | None) -> FrictionModel | None:
    """'none' -> None, 'coulomb', 'learned' (the current learned model) or a trained model's name."""
    if name == "none":
        return None
    if name == "coulomb":
        return FrictionModel.coulomb()
    if name == "learned":
        if current is None:
            raise RequestError("friction_model 'learned' asked for, but no learned model has been received yet")
        return learned[current]
    if name in learned:
        return learned[name]
    known = ["none", "coulomb", "learned"] + sorted(learned)
    raise RequestError(f"unknown friction_model '{name}'; known: {known}")


def build_problem(
    request: TransportRequest,
    robot: TrayRobot,
    current_q: np.ndarray | None,
    seed: np.ndarray,
    learned: Mapping[str, FrictionModel],
    current_model: str | None,
    current_age: float = 0.0,
    max_current_age: float = math.inf,
) -> TransportProblem:
    """Check the request and make the planner's problem; RequestError says what is wrong.

    current_age: s since current_q arrived; starting from a state older than
    max_current_age (a stalled /joint_states) is refused.
    """
    if not math.isfinite(request.duration) or request.duration < 0.0:
        raise RequestError(f"duration must be >= 0 s (0: time-optimal), got {request.duration}")
    if request.duration > MAX_DURATION:
        raise RequestError(f"duration {request.duration} s exceeds the {MAX_DURATION} s limit")
    if not math.isfinite(request.max_planning_time) or request.max_planning_time < 0.0:
        raise RequestError(
            f"max_planning_time must be >= 0 s (0: the planner's default), got {request.max_planning_time}"
        )
    for what, frame in (("goal", request.goal_frame), ("start", request.start_frame)):
        if (what == "goal" or request.start_pose is not None) and frame not in FRAMES:
            raise RequestError(f"unknown {what} frame '{frame}': use one of {FRAMES}")
    check_objects(request.objects, robot.tray_radius)
    friction = resolve_friction(request.friction_model, learned, current_model)

    if request.start_pose is None:
        if current_q is None:
            raise RequestError("start from the current state asked for, but no /joint_states has arrived")
        if current_age > max_current_age:
            raise RequestError(
                f"start from the current state asked for, but the latest /joint_states is {current_age:.2f} s old "
                f"(limit {max_current_age} s): is the driver running?"
            )
        q_start = np.asarray(current_q, dtype=float)
    else:
        try:
            q_start = robot.ik_tray_nearest(
                request.start_pose, request.start_frame, current_q if current_q is not None else seed
            )
        except UnreachablePose as error:
            raise RequestError(f"start pose: {error}") from None
    try:
        q_goal = robot.ik_tray_nearest(request.goal_pose, request.goal_frame, q_start)
    except UnreachablePose as error:
        raise RequestError(f"goal pose: {error}") from None

    if friction is not None and request.objects:
        # At rest at either end only gravity acts: a tray tilted past mu_s cannot hold the objects.
        centroids = np.array([o.centroid for o in request.objects], dtype=float)
        mu_s = np.array([o.mu_s for o in request.objects])
        rest = np.zeros((2, 6))
        margins, _ = friction_margin(robot, np.vstack([q_start, q_goal]), rest, rest, centroids, mu_s, friction)
        for end, row in zip(("start", "goal"), margins):
            if np.any(row < 0.0):
                name = request.objects[int(np.argmin(row))].name
                raise RequestError(f"object '{name}' slides at the {end} pose even at rest: the tray is tilted too far")
    return TransportProblem(
        q_start, q_goal, list(request.objects), friction, request.duration, request.max_planning_time
    )


def check_executed_friction(
    robot: TrayRobot,
    executed: JointTrajectoryData,
    objects: list[TransportedObject],
    rate: float = 500.0,
    tolerance: float = 1e-3,
) -> None:
    """TrajectoryRejected if the executed motion leaves an object's Coulomb cone.

    `executed` (columns in robot.joint_names order, from t = 0) is sampled by the
    controller's interpolation at `rate` Hz and at its end; an object whose exact margin
    mu_s (a . n) - ||t|| drops below -tolerance (m/s^2) at any sample would slide.
    """
    if not objects:
        return
    times = np.append(np.arange(0.0, executed.duration, 1.0 / rate), executed.duration)
    q, qd, qdd = sample(executed, times)
    centroids = np.array([o.centroid for o in objects], dtype=float)
    margins, _ = friction_margin(robot, q, qd, qdd, centroids, [o.mu_s for o in objects], FrictionModel.coulomb())
    worst = np.unravel_index(int(np.argmin(margins)), margins.shape)
    if margins[worst] < -tolerance:
        raise TrajectoryRejected(
            f"friction cone broken: object '{objects[worst[1]].name}' (mu_s {objects[worst[1]].mu_s}) would slide "
            f"{times[worst[0]]:.3f} s in, margin {margins[worst]:.3f} m/s^2"
        )
