"""The executed motion's state on the detector's 2 ms bins, and the friction demand of each object.

What the background model and the plausibility gate need, computed once per execution from
the motion the controller executes (tray_transport.model.trajectory: the JTC's interpolation, t = 0
at the motion start), at every bin time:

- the tray's motion (at the origin of the `tray` frame): speed (m/s), classical acceleration
  magnitude (m/s^2), jerk magnitude (m/s^3, the acceleration differentiated over the bins);
- the joint speeds |qd| (rad/s) and accelerations |qdd| (rad/s^2), each joint: what the
  motors and gears sound like;
- per object on the tray, the demand ratio ||t|| / (mu_s s), s = a . n and t = a - s n, with a
  the inertial acceleration at its centroid (tray_transport.physics.inertial.inertial_kinematics:
  classical acceleration minus g, Euler, Coriolis and centrifugal terms included), n the tray
  normal: the friction the object needs as a fraction of what static friction gives. It is
  the paper's ||a|| / (mu_s g) on a level line, and holds on a tilted, turning tray. Where the
  object is not pressed on the tray (s <= 0) the ratio is +inf (nothing holds it).

Vectors are in Pinocchio's world frame, `base_link`; only norms and the ratio are kept, which
do not depend on it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import TrayRobot
from tray_transport.model.trajectory import JointTrajectoryData, sample
from tray_transport.physics.friction import contact_terms
from tray_transport.physics.inertial import inertial_kinematics

BIN_S = 0.002  # s: one controller step, the detector's time bin


def demand_ratio(normal_acceleration: np.ndarray, tangential_sq: np.ndarray, mu_s) -> np.ndarray:
    """||t|| / (mu_s s) from s (m/s^2), ||t||^2 (m^2/s^4) and mu_s (broadcast); +inf where s <= 0."""
    s = np.asarray(normal_acceleration, dtype=float)
    tangential = np.sqrt(np.maximum(np.asarray(tangential_sq, dtype=float), 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = tangential / (np.asarray(mu_s, dtype=float) * s)
    return np.where(s > 0.0, ratio, np.inf)


@dataclasses.dataclass(frozen=True)
class ObjectDemand:
    """What one instant of the motion asks of the objects' friction."""

    time: float  # s from the motion start
    names: tuple[str, ...]
    ratios: np.ndarray  # (m,) ||t|| / (mu_s s), +inf where lifted
    speeds: np.ndarray  # (m,) m/s, speed of each centroid
    acceleration: np.ndarray  # (m, 3) m/s^2, inertial acceleration a at each centroid, base_link
    velocity: np.ndarray  # (m, 3) m/s, velocity of each centroid, base_link
    normal: np.ndarray  # (3,) tray outward normal, base_link

    @property
    def worst(self) -> int:
        """Index of the object with the highest demand ratio."""
        return int(np.argmax(self.ratios))

    @property
    def ratios_by_name(self) -> dict[str, float]:
        """Every object's ratio by name, in the objects' order (SlipEvent's object_names, demand_ratios)."""
        return {name: float(r) for name, r in zip(self.names, self.ratios)}


def object_demand(
    robot: TrayRobot, executed: JointTrajectoryData, time: float, objects: Sequence[TransportedObject]
) -> ObjectDemand:
    """The demand on every object at `time` (s from the motion start) along the executed motion."""
    q, qd, qdd = sample(executed, [time])
    return object_demand_at(robot, q[0], qd[0], qdd[0], objects, time)


def object_demand_at(
    robot: TrayRobot, q, qd, qdd, objects: Sequence[TransportedObject], time: float = 0.0
) -> ObjectDemand:
    """The demand on every object in one joint state (rad, rad/s, rad/s^2, robot.joint_names order)."""
    if not objects:
        raise ValueError("no objects on the tray: there is no demand ratio")
    q, qd, qdd = (np.asarray(x, dtype=float).reshape(1, -1) for x in (q, qd, qdd))
    centroids = np.array([o.centroid for o in objects], dtype=float)
    mu_s = np.array([o.mu_s for o in objects], dtype=float)
    kin = inertial_kinematics(robot, q, qd, qdd, centroids, derivatives=False)
    s, tangential_sq, _, _ = contact_terms(kin, mu_s, None)
    return ObjectDemand(
        time=float(time),
        names=tuple(o.name for o in objects),
        ratios=demand_ratio(s, tangential_sq, mu_s)[0],
        speeds=np.linalg.norm(kin.velocity[0], axis=-1),
        acceleration=kin.acceleration[0].copy(),
        velocity=kin.velocity[0].copy(),
        normal=kin.normal[0].copy(),
    )


@dataclasses.dataclass(frozen=True)
class MotionStates:
    """The executed motion at the detector's bins (T bins; m objects, possibly none)."""

    times: np.ndarray  # (T,) s from the motion start, every BIN_S
    tray_speed: np.ndarray  # (T,) m/s
    tray_acceleration: np.ndarray  # (T,) m/s^2, classical (gravity not included)
    tray_jerk: np.ndarray  # (T,) m/s^3
    joint_speeds: np.ndarray  # (T, 6) rad/s, absolute
    joint_accelerations: np.ndarray  # (T, 6) rad/s^2, absolute
    object_names: tuple[str, ...] = ()
    demand_ratios: np.ndarray | None = None  # (T, m) ||t|| / (mu_s s), +inf where lifted
    centroid_speeds: np.ndarray | None = None  # (T, m) m/s, each object's centroid
    duration: float = 0.0  # s, the executed motion's duration

    def __len__(self) -> int:
        return len(self.times)

    @property
    def max_demand_ratio(self) -> np.ndarray:
        """(T,) the highest ratio over the objects at each bin (0 with no objects)."""
        if self.demand_ratios is None or self.demand_ratios.shape[1] == 0:
            return np.zeros(len(self.times))
        return self.demand_ratios.max(axis=1)

    def with_objects(
        self, robot: TrayRobot, executed: JointTrajectoryData, objects: Sequence[TransportedObject]
    ) -> MotionStates:
        """The same bins with the demand ratios of `objects` (the tray's load may be set after the motion)."""
        names, ratios, speeds = _demand_ratios(robot, executed, self.times, objects)
        return dataclasses.replace(self, object_names=names, demand_ratios=ratios, centroid_speeds=speeds)


def bin_times(duration: float, lead: float = 0.0, tail: float = 0.0, bin_s: float = BIN_S) -> np.ndarray:
    """Bin times (s from the motion start) from -lead to duration + tail, every bin_s, on the grid k * bin_s."""
    first, last = -int(round(lead / bin_s)), int(np.floor((duration + tail) / bin_s + 1e-9))
    return np.arange(first, last + 1) * bin_s


def _demand_ratios(robot, executed, times, objects) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    if not objects:
        return (), np.zeros((len(times), 0)), np.zeros((len(times), 0))
    q, qd, qdd = sample(executed, times)
    centroids = np.array([o.centroid for o in objects], dtype=float)
    mu_s = np.array([o.mu_s for o in objects], dtype=float)
    kin = inertial_kinematics(robot, q, qd, qdd, centroids, derivatives=False)
    s, tangential_sq, _, _ = contact_terms(kin, mu_s, None)
    return tuple(o.name for o in objects), demand_ratio(s, tangential_sq, mu_s), np.linalg.norm(kin.velocity, axis=-1)


def motion_states(
    robot: TrayRobot, executed: JointTrajectoryData, times: np.ndarray, objects: Sequence[TransportedObject] = ()
) -> MotionStates:
    """The executed motion (columns in robot.joint_names order, t = 0 at its start) at `times` (s).

    Before t = 0 the arm rests at the first point, after the end at the last one (the JTC's
    hold). The jerk is the tray acceleration's central difference over the bins.
    """
    times = np.asarray(times, dtype=float)
    q, qd, qdd = sample(executed, times)
    kin = inertial_kinematics(robot, q, qd, qdd, np.zeros((1, 3)), derivatives=False)
    classical = kin.acceleration[:, 0, :] + robot.model.gravity.linear  # a = classical - g
    if len(times) > 1:
        jerk = np.linalg.norm(np.gradient(classical, times, axis=0), axis=1)
    else:
        jerk = np.zeros(len(times))
    names, ratios, speeds = _demand_ratios(robot, executed, times, objects)
    return MotionStates(
        times=times,
        tray_speed=np.linalg.norm(kin.velocity[:, 0, :], axis=1),
        tray_acceleration=np.linalg.norm(classical, axis=1),
        tray_jerk=jerk,
        joint_speeds=np.abs(qd),
        joint_accelerations=np.abs(qdd),
        object_names=names,
        demand_ratios=ratios,
        centroid_speeds=speeds,
        duration=executed.duration,
    )
