"""Conversions between ROS messages and the core's plain types (one place for all nodes)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import TransformStamped
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from tray_transport.model.link_transforms import LinkTransform
from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import BASE_FROM_BASE_LINK
from tray_transport.model.trajectory import JointTrajectoryData, TrajectoryRejected
from tray_transport.physics.tray_motion import TrayMotionSample


def duration_to_seconds(duration: Duration) -> float:
    return duration.sec + duration.nanosec * 1e-9


def seconds_to_duration(seconds: float) -> Duration:
    nanoseconds = int(round(seconds * 1e9))
    return Duration(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def time_to_nanoseconds(stamp: Time) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def nanoseconds_to_time(nanoseconds: int) -> Time:
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def transform_msg(link: LinkTransform, stamp: Time) -> TransformStamped:
    """A link's pose in its parent's frame as a TF transform (m, unit quaternion)."""
    msg = TransformStamped()
    msg.header.stamp, msg.header.frame_id, msg.child_frame_id = stamp, link.parent, link.child
    x, y, z = (float(v) for v in link.matrix[:3, 3])
    msg.transform.translation.x, msg.transform.translation.y, msg.transform.translation.z = x, y, z
    rotation = pin.Quaternion(link.matrix[:3, :3])
    rotation.normalize()
    msg.transform.rotation.x, msg.transform.rotation.y = float(rotation.x), float(rotation.y)
    msg.transform.rotation.z, msg.transform.rotation.w = float(rotation.z), float(rotation.w)
    return msg


def trajectory_from_msg(msg: JointTrajectory) -> JointTrajectoryData:
    """JointTrajectory -> JointTrajectoryData; raises TrajectoryRejected on inconsistent sizes.

    Velocities (accelerations) are used only when every point carries them, as the JTC does.
    """
    n = len(msg.joint_names)
    points = msg.points
    for index, point in enumerate(points):
        if len(point.positions) != n:
            raise TrajectoryRejected(f"point {index} has {len(point.positions)} positions for {n} joints")
        for field in ("velocities", "accelerations"):
            size = len(getattr(point, field))
            if size not in (0, n):
                raise TrajectoryRejected(f"point {index} has {size} {field} for {n} joints")

    def column(field: str) -> np.ndarray | None:
        if points and all(len(getattr(p, field)) == n for p in points):
            return np.array([list(getattr(p, field)) for p in points], dtype=float).reshape(len(points), n)
        return None

    return JointTrajectoryData(
        joint_names=tuple(msg.joint_names),
        times=np.array([duration_to_seconds(p.time_from_start) for p in points], dtype=float),
        positions=np.array([list(p.positions) for p in points], dtype=float).reshape(len(points), n),
        velocities=column("velocities"),
        accelerations=column("accelerations"),
    )


def trajectory_to_msg(trajectory: JointTrajectoryData, stamp: Time | None = None) -> JointTrajectory:
    msg = JointTrajectory()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.joint_names = list(trajectory.joint_names)
    for k, t in enumerate(trajectory.times):
        point = JointTrajectoryPoint()
        point.positions = trajectory.positions[k].tolist()
        if trajectory.velocities is not None:
            point.velocities = trajectory.velocities[k].tolist()
        if trajectory.accelerations is not None:
            point.accelerations = trajectory.accelerations[k].tolist()
        point.time_from_start = seconds_to_duration(float(t))
        msg.points.append(point)
    return msg


def transport_object_from_msg(msg) -> TransportedObject:
    """tray_transport_interfaces/TransportObject -> TransportedObject (values unchecked)."""
    return TransportedObject(
        name=msg.name,
        centroid=(msg.centroid.x, msg.centroid.y, msg.centroid.z),
        mu_s=msg.mu_s,
        mass=msg.mass,
        material=msg.material,
    )


def transport_object_to_msg(obj: TransportedObject):
    """TransportedObject -> tray_transport_interfaces/TransportObject (centroid in `tray`, m)."""
    from tray_transport_interfaces.msg import TransportObject

    msg = TransportObject(name=obj.name, material=obj.material, mass=float(obj.mass), mu_s=float(obj.mu_s))
    msg.centroid.x, msg.centroid.y, msg.centroid.z = (float(c) for c in obj.centroid)
    return msg


def slip_event_msg(
    motion: TrayMotionSample,
    stamp_ns: int,
    onset_ns: int,
    joint_state,
    sliding: TransportedObject,
    score: float,
    demand_ratios: dict[str, float],
):
    """A SlipEvent: the tray's motion at the onset (world frame in, `base` frame out) and every object's
    demand ratio ||t|| / (mu_s s) there (`demand_ratios`, by name; +inf: lifted); alpha is the sliding
    object's."""
    from tray_transport_interfaces.msg import SlipEvent

    velocity, acceleration = BASE_FROM_BASE_LINK @ motion.velocity, BASE_FROM_BASE_LINK @ motion.acceleration
    event = SlipEvent()
    event.header.stamp = nanoseconds_to_time(stamp_ns)
    event.header.frame_id = "base"
    event.onset_time = nanoseconds_to_time(onset_ns)
    if joint_state is not None:
        event.joint_state = joint_state
    event.tray_linear_velocity.x, event.tray_linear_velocity.y, event.tray_linear_velocity.z = velocity.tolist()
    event.tray_linear_acceleration.x, event.tray_linear_acceleration.y, event.tray_linear_acceleration.z = (
        acceleration.tolist()
    )
    event.speed, event.acceleration = float(np.linalg.norm(velocity)), float(np.linalg.norm(acceleration))
    event.score = float(score)
    event.object_name, event.material, event.mu_s = sliding.name, sliding.material, sliding.mu_s
    event.alpha = float(demand_ratios[sliding.name])
    event.object_names = list(demand_ratios)
    event.demand_ratios = [float(r) for r in demand_ratios.values()]
    return event
