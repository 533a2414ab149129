"""Data-collection motions: time-optimal straight horizontal tray moves with Ruckig.

As in the paper (after GOMP-ST): the tray moves level along a straight line between two
points, velocity and acceleration along the line, time-optimal under an acceleration and a
jerk limit. Ruckig plans the path coordinate s in [0, L] with the limits applied to it
(which is the limit projected on the line direction); the tray pose follows by the analytic
IK, and joint velocities and accelerations come from the tray Jacobian, so the controller's
quintic through the points follows the line.

`CollectionGrid` is the grid of acceleration and jerk limits (config/collection.yaml) and the
order its executions run in: per setting, the object-free executions (which calibrate the
slip detector), then the object-free checks, then each object's executions, alternating out
and back so that every execution starts where the previous one ended. Its optional `arcs`
(ArcSettings) add the planner's own motions at constant friction levels after the lines, in the
same order per level: they slide at the tray speeds transports reach.

Positions in `base` (m), velocities m/s, accelerations m/s^2.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import ruckig

from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import BASE_FROM_BASE_LINK, TrayRobot, level_tray_pose
from tray_transport.model.trajectory import JointTrajectoryData


@dataclasses.dataclass
class LineProfile:
    """A planned straight tray move sampled at the controller rate, in `base`."""

    times: np.ndarray  # (N,) s from motion start
    positions: np.ndarray  # (N, 3) m
    velocities: np.ndarray  # (N, 3) m/s
    accelerations: np.ndarray  # (N, 3) m/s^2
    acceleration_limit: float
    jerk_limit: float

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def speed(self) -> np.ndarray:
        return np.linalg.norm(self.velocities, axis=1)

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Planned velocity and acceleration (base frame) at time t (s), interpolated."""
        velocity = np.array([np.interp(t, self.times, self.velocities[:, i]) for i in range(3)])
        acceleration = np.array([np.interp(t, self.times, self.accelerations[:, i]) for i in range(3)])
        return velocity, acceleration


def straight_line_profile(
    start, goal, acceleration_limit: float, jerk_limit: float, velocity_limit: float = 3.0, rate: float = 500.0
) -> LineProfile:
    """The time-optimal rest-to-rest move along the line from start to goal (m, base)."""
    start, goal = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    length = float(np.linalg.norm(goal - start))
    if length <= 0.0:
        raise ValueError("start and goal of a line must differ")
    direction = (goal - start) / length
    params = ruckig.InputParameter(1)
    params.current_position, params.target_position = [0.0], [length]
    params.max_velocity, params.max_acceleration, params.max_jerk = [velocity_limit], [acceleration_limit], [jerk_limit]
    trajectory = ruckig.Trajectory(1)
    if ruckig.Ruckig(1).calculate(params, trajectory) not in (ruckig.Result.Working, ruckig.Result.Finished):
        raise ValueError(f"Ruckig found no profile for a {length:.3f} m line")
    times = np.append(np.arange(0.0, trajectory.duration, 1.0 / rate), trajectory.duration)
    path = np.array([trajectory.at_time(t)[:3] for t in times])[:, :, 0]  # s, s', s''
    return LineProfile(
        times,
        start + np.outer(path[:, 0], direction),
        np.outer(path[:, 1], direction),
        np.outer(path[:, 2], direction),
        acceleration_limit,
        jerk_limit,
    )


def line_joint_trajectory(robot: TrayRobot, profile: LineProfile, seed, yaw: float = 0.0) -> JointTrajectoryData:
    """The profile as a joint trajectory for the controller, tray level at `yaw` (rad).

    Points at every profile time after 0 (the controller starts from the arm at rest at the
    first pose); positions by IK nearest the previous point, velocities J^-1 [v; 0] and
    accelerations J^-1 ([a; 0] - Jdot qd), the tray's twist in Pinocchio's world frame.
    """
    model, data, frame = robot.model, robot.data, robot.tray_frame
    q = robot.ik_tray_nearest(level_tray_pose(profile.positions[0], yaw), seed=seed)
    positions, velocities, accelerations = [], [], []
    zeros3 = np.zeros(3)
    for position, velocity, acceleration in zip(profile.positions, profile.velocities, profile.accelerations):
        q = robot.ik_tray_nearest(level_tray_pose(position, yaw), seed=q)
        jacobian = pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)
        qd = np.linalg.solve(jacobian, np.concatenate([BASE_FROM_BASE_LINK @ velocity, zeros3]))
        pin.forwardKinematics(model, data, q, qd, np.zeros(6))
        drift = pin.getFrameClassicalAcceleration(model, data, frame, pin.LOCAL_WORLD_ALIGNED).vector
        qdd = np.linalg.solve(jacobian, np.concatenate([BASE_FROM_BASE_LINK @ acceleration, zeros3]) - drift)
        positions.append(q)
        velocities.append(qd)
        accelerations.append(qdd)
    positions, velocities, accelerations = (np.array(x) for x in (positions, velocities, accelerations))
    velocities[-1] = 0.0  # the controller wants an exact stop; Ruckig ends at rest
    return JointTrajectoryData(robot.joint_names, profile.times[1:], positions[1:], velocities[1:], accelerations[1:])


LINE = "line"
ARC = "arc"


@dataclasses.dataclass(frozen=True)
class GridExecution:
    """One execution of the collection grid: a Ruckig line (acceleration and jerk limits) or a planner arc
    (kind ARC: the planner's transport at the constant friction scale `level`, see ArcSettings)."""

    acceleration_limit: float  # m/s^2 (0 for an arc)
    jerk_limit: float  # m/s^3 (0 for an arc)
    direction: str  # "out": line start to goal; "back": goal to start
    purpose: str  # "calibration" (object-free, teaches the detector), "check" (object-free), "object"
    repetition: int
    object: TransportedObject | None = None
    kind: str = LINE
    level: float = 0.0  # an arc's constant alpha

    @property
    def setting(self) -> tuple:
        """What one trajectory is planned for: executions of one setting and direction move alike."""
        return (self.kind, self.acceleration_limit, self.jerk_limit, self.level)

    @property
    def id(self) -> str:
        """A name unique within the grid, usable as a file name."""
        what = self.object.name if self.object else self.purpose
        if self.kind == ARC:
            return f"arc_c{self.level:.2f}_{self.direction}_{what}_{self.repetition}"
        return f"a{self.acceleration_limit:.2f}_j{self.jerk_limit:.2f}_{self.direction}_{what}_{self.repetition}"


@dataclasses.dataclass(frozen=True)
class ArcSettings:
    """Planner arcs of the collection (the `arcs` block of config/collection.yaml).

    The collection lines are 0.5 m long: an object that does not slide early on them never gets fast,
    so they hear slips at 0.13-0.46 m/s only, while transports reach tray speeds of ~1.6 m/s, tilting
    the tray into the acceleration. An arc is the planner's own time-optimal transport between two
    level tray positions (m, `base`) for the reference object with alpha held at `level` at every
    speed (Coulomb with mu_s scaled by level): the planner keeps the demand near level * mu_s wherever
    it is fast, and the object slides where the vibration has brought alpha_true below that, which is
    at a higher speed for a lower level. Each level runs `calibrations_per_direction` object-free
    executions (the detector's references of that trajectory) and then each object's.

    The arcs carry objects of their own: flat coupons of the materials at the tray centre. The
    tray rotates fast on an arc, and the demand on an object 4 cm above the tray (the collection's
    glass) differs from the demand at the tray origin by more than the demand itself (at a glass
    slip on a 0.45 arc: 0.45 at the centroid, 0.71 at the origin); the slip detector reports the
    tray origin's motion, which is a coupon's (1 mm: within 0.02 of alpha about a slip).
    """

    start: tuple[float, float, float]
    goal: tuple[float, float, float]
    levels: tuple[float, ...]
    reference_object: str  # of `objects`: the arcs are planned for it (the most slippery: the others slide later)
    objects: tuple[TransportedObject, ...]
    executions_per_direction: int = 3
    calibrations_per_direction: int = 3

    def check(self) -> None:
        """Raises ValueError naming the first bad field."""
        objects = self.objects
        if not objects or len({o.name for o in objects}) != len(objects):
            raise ValueError("arcs: objects must be a non-empty list of objects with unique names")
        if not self.levels or min(self.levels) <= 0.0 or max(self.levels) > 1.0:
            raise ValueError("arcs: levels must be a non-empty list of friction scales in (0, 1]")
        if len(set(self.levels)) != len(self.levels):
            raise ValueError("arcs: levels must differ")
        if self.reference_object not in {o.name for o in objects}:
            raise ValueError(f"arcs: reference_object {self.reference_object!r} is not one of the objects")
        if self.executions_per_direction < 1:
            raise ValueError("arcs: executions_per_direction must be >= 1")
        if self.calibrations_per_direction < 3:
            raise ValueError("arcs: calibrations_per_direction must be >= 3 (the detector calibrates on them)")
        if np.allclose(self.start, self.goal):
            raise ValueError("arcs: start and goal must differ")

    def reference(self, level: float) -> TransportedObject:
        """The reference object with mu_s scaled by `level`: what the planner plans an arc for."""
        obj = next(o for o in self.objects if o.name == self.reference_object)
        return dataclasses.replace(obj, mu_s=obj.mu_s * level)


@dataclasses.dataclass(frozen=True)
class CollectionGrid:
    """The grid of Ruckig line moves (config/collection.yaml), positions in `base` (m)."""

    line_start: tuple[float, float, float]
    line_goal: tuple[float, float, float]
    yaw: float  # rad
    acceleration_limits: tuple[float, ...]  # m/s^2
    jerk_limits: tuple[float, ...]  # m/s^3
    executions_per_direction: int
    objects: tuple[TransportedObject, ...]
    object_free_checks_per_direction: int = 0
    start_delay: float = 0.3  # s
    settle_time: float = 0.3  # s
    arcs: ArcSettings | None = None

    @classmethod
    def load(cls, path) -> CollectionGrid:
        import yaml

        with open(path, encoding="utf-8") as stream:
            raw = yaml.safe_load(stream)
        objects = _objects(raw["objects"])
        grid = cls(
            tuple(float(x) for x in raw["line"]["start"]),
            tuple(float(x) for x in raw["line"]["goal"]),
            float(raw["line"].get("yaw", 0.0)),
            tuple(float(x) for x in raw["acceleration_limits"]),
            tuple(float(x) for x in raw["jerk_limits"]),
            int(raw["executions_per_direction"]),
            objects,
            int(raw.get("object_free_checks_per_direction", 0)),
            float(raw.get("start_delay", 0.3)),
            float(raw.get("settle_time", 0.3)),
            _arcs(raw.get("arcs")),
        )
        grid.check()
        return grid

    def check(self) -> None:
        """Raises ValueError naming the first bad field."""
        if not self.acceleration_limits or min(self.acceleration_limits) <= 0.0:
            raise ValueError("acceleration_limits must be a non-empty list of positive values (m/s^2)")
        if not self.jerk_limits or min(self.jerk_limits) <= 0.0:
            raise ValueError("jerk_limits must be a non-empty list of positive values (m/s^3)")
        if self.executions_per_direction < 3:
            raise ValueError("executions_per_direction must be >= 3 (the detector calibrates on them)")
        if np.allclose(self.line_start, self.line_goal):
            raise ValueError("line start and goal must differ")
        if len({o.name for o in self.objects}) != len(self.objects):
            raise ValueError("object names must be unique")
        if self.arcs is not None:
            self.arcs.check()

    def settings(self) -> list[tuple[float, float]]:
        return [(a, j) for a in self.acceleration_limits for j in self.jerk_limits]

    def executions(self) -> list[GridExecution]:
        """Every execution, in the order to run them."""
        runs = []
        for a, j in self.settings():
            blocks = [("calibration", None, self.executions_per_direction)]
            blocks.append(("check", None, self.object_free_checks_per_direction))
            blocks += [("object", o, self.executions_per_direction) for o in self.objects]
            for purpose, obj, count in blocks:
                for repetition in range(count):
                    for direction in ("out", "back"):
                        runs.append(GridExecution(a, j, direction, purpose, repetition, obj))
        for level in self.arcs.levels if self.arcs else ():
            blocks = [("calibration", None, self.arcs.calibrations_per_direction)]
            blocks += [("object", o, self.arcs.executions_per_direction) for o in self.arcs.objects]
            for purpose, obj, count in blocks:
                for repetition in range(count):
                    for direction in ("out", "back"):
                        runs.append(GridExecution(0.0, 0.0, direction, purpose, repetition, obj, ARC, level))
        return runs

    def endpoints(self, direction: str, kind: str = LINE) -> tuple[tuple[float, ...], tuple[float, ...]]:
        start, goal = (self.arcs.start, self.arcs.goal) if kind == ARC else (self.line_start, self.line_goal)
        return (start, goal) if direction == "out" else (goal, start)

    def profile(self, execution: GridExecution, rate: float = 500.0) -> LineProfile:
        if execution.kind == ARC:
            raise ValueError(f"{execution.id} is a planner arc: it has no line profile")
        return straight_line_profile(
            *self.endpoints(execution.direction), execution.acceleration_limit, execution.jerk_limit, rate=rate
        )


def _objects(raw: list[dict]) -> tuple[TransportedObject, ...]:
    return tuple(
        TransportedObject(
            o["name"],
            tuple(float(c) for c in o["centroid"]),
            float(o["mu_s"]),
            float(o.get("mass", 0.1)),
            o.get("material", ""),
        )
        for o in raw
    )


def _arcs(raw: dict | None) -> ArcSettings | None:
    if raw is None:
        return None
    return ArcSettings(
        tuple(float(x) for x in raw["start"]),
        tuple(float(x) for x in raw["goal"]),
        tuple(float(x) for x in raw["levels"]),
        str(raw["reference_object"]),
        _objects(raw["objects"]),
        int(raw.get("executions_per_direction", 3)),
        int(raw.get("calibrations_per_direction", 3)),
    )


@dataclasses.dataclass
class RecordedTrial:
    """One recorded execution's microphone signal, aligned to its motion start."""

    audio: np.ndarray  # float32 samples of the first channel, [-1, 1]
    audio_start: float  # s, time of audio[0] relative to the motion start (negative: before it)
    sample_rate: int  # Hz


def load_recorded_trial(bag_path, audio_topic: str | None = None) -> RecordedTrial:
    """The audio of a bag written by `tray-transport collect`, gaps (dropped chunks) filled with zeros.

    The motion start is the header stamp of the planned trajectory in the bag; `audio_topic`
    None takes the bag's only AudioChunk topic.
    """
    from tray_transport.data.recording import read_bag

    chunks, motion_start_ns = [], None
    for topic, _, msg in read_bag(bag_path):
        msgtype = type(msg).__name__  # rosbags names classes like trajectory_msgs__msg__JointTrajectory
        if msgtype.endswith("__JointTrajectory"):
            motion_start_ns = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        elif msgtype.endswith("__AudioChunk") and (audio_topic is None or topic == audio_topic):
            chunks.append(msg)
    if motion_start_ns is None or not chunks:
        raise ValueError(f"{bag_path} holds no planned trajectory or no audio")
    chunks.sort(key=lambda c: c.first_sample_index)
    first, rate = chunks[0], int(chunks[0].sample_rate)
    frames = [np.asarray(c.data, dtype=np.float32).reshape(-1, max(1, c.channels))[:, 0] for c in chunks]
    total = chunks[-1].first_sample_index + len(frames[-1]) - first.first_sample_index
    audio = np.zeros(total, dtype=np.float32)
    for chunk, samples in zip(chunks, frames):
        offset = chunk.first_sample_index - first.first_sample_index
        audio[offset : offset + len(samples)] = samples
    first_ns = first.header.stamp.sec * 10**9 + first.header.stamp.nanosec
    return RecordedTrial(audio, (first_ns - motion_start_ns) * 1e-9, rate)
