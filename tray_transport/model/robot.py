"""The UR arm with its tray as a Pinocchio model: poses, tray normal, point velocities, IK.

Frames: Pinocchio's world is `base_link` (the URDF root). Poses can be asked for in `base`
(the UR controller frame used by the paper's coordinates) or `base_link`; `base` is
`base_link` turned by pi about z. Vectors returned by the velocity helpers are in `base`.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from tray_transport.model import ur_ik
from tray_transport.model.description import RobotConfig, urdf_xml
from tray_transport.model.ur_ik import UnreachablePose
from tray_transport.resources import DEFAULT_ROBOT_CONFIG

FRAMES = ("base", "base_link")

# Rotation taking vectors from base_link to base coordinates (and back: it is its own inverse).
BASE_FROM_BASE_LINK = np.diag([-1.0, -1.0, 1.0])
_BASE_FROM_BASE_LINK_4 = np.diag([-1.0, -1.0, 1.0, 1.0])


class UnknownFrame(ValueError):
    """A pose was given in a frame other than `base` or `base_link`."""


def pose_in_base(pose: np.ndarray, frame: str) -> np.ndarray:
    """A 4x4 pose given in `frame` ('base' or 'base_link'), expressed in `base`."""
    if frame == "base":
        return np.asarray(pose, dtype=float)
    if frame == "base_link":
        return _BASE_FROM_BASE_LINK_4 @ pose
    raise UnknownFrame(f"unknown frame '{frame}': poses must be in one of {FRAMES}")


def pose_from_base(pose_base: np.ndarray, frame: str) -> np.ndarray:
    """A 4x4 pose in `base`, expressed in `frame` ('base' or 'base_link')."""
    return pose_in_base(pose_base, frame)  # the turn by pi about z is its own inverse


class TrayRobot:
    """Kinematics of the arm and its tray; one instance holds its own Pinocchio Data."""

    def __init__(self, config: RobotConfig | None = None):
        self.config = config or RobotConfig.load(DEFAULT_ROBOT_CONFIG)
        ur_ik.check_ur_dh(self.config.dh)
        self.model = pin.buildModelFromXML(urdf_xml(self.config))
        self.data = self.model.createData()
        self.joint_names = tuple(self.config.joint_names)
        self.lower = self.config.position_lower.copy()
        self.upper = self.config.position_upper.copy()
        self.velocity_limit = self.config.velocity_limit.copy()
        self.tray_frame = self.model.getFrameId("tray")
        self.tool0_frame = self.model.getFrameId("tool0")
        self.base_frame = self.model.getFrameId("base")
        self.tray_radius = self.config.tray.radius
        # tool0 -> tray: a pure offset along tool0's z.
        self._tray_in_tool0 = np.eye(4)
        self._tray_in_tool0[2, 3] = self.config.tray.tool0_to_tray

    @classmethod
    def from_config_file(cls, path: str | Path) -> TrayRobot:
        return cls(RobotConfig.load(path))

    # Forward kinematics -------------------------------------------------------------------
    def frame_pose(self, q: ArrayLike, frame_id: int, frame: str = "base") -> np.ndarray:
        """Pose (4x4) of model frame `frame_id` at joint angles q (rad), in `frame`."""
        pin.forwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        pose_base_link = pin.updateFramePlacement(self.model, self.data, frame_id).homogeneous
        return pose_from_base(pose_in_base(pose_base_link, "base_link"), frame)

    def tray_pose(self, q: ArrayLike, frame: str = "base") -> np.ndarray:
        """f_k(q): pose of the `tray` frame (centre of the top surface) in `frame`."""
        return self.frame_pose(q, self.tray_frame, frame)

    def tool0_pose(self, q: ArrayLike, frame: str = "base") -> np.ndarray:
        return self.frame_pose(q, self.tool0_frame, frame)

    def tray_normal(self, q: ArrayLike, frame: str = "base") -> np.ndarray:
        """f_n(q): unit outward normal of the tray surface (the tray's z axis) in `frame`."""
        return self.tray_pose(q, frame)[:3, 2]

    def point_velocity(self, q: ArrayLike, qd: ArrayLike, point_in_tray: ArrayLike = (0.0, 0.0, 0.0)) -> np.ndarray:
        """Linear velocity (m/s, `base` frame) of a point fixed to the tray, given in the tray frame."""
        q = np.asarray(q, dtype=float)
        pin.forwardKinematics(self.model, self.data, q, np.asarray(qd, dtype=float))
        placement = pin.updateFramePlacement(self.model, self.data, self.tray_frame)
        twist = pin.getFrameVelocity(self.model, self.data, self.tray_frame, pin.LOCAL_WORLD_ALIGNED)
        offset = placement.rotation @ np.asarray(point_in_tray, dtype=float)
        return BASE_FROM_BASE_LINK @ (twist.linear + np.cross(twist.angular, offset))

    # Inverse kinematics -------------------------------------------------------------------
    def ik_tool0(self, pose: np.ndarray, frame: str = "base", seed: ArrayLike | None = None) -> np.ndarray:
        """Every IK solution for tool0 at `pose` within the joint limits, nearest `seed` first (k x 6)."""
        seed = np.zeros(6) if seed is None else np.asarray(seed, dtype=float)
        pose_base = pose_in_base(pose, frame)
        solutions = ur_ik.inverse_all(self.config.dh, pose_base, q6_at_singularity=float(seed[5]))
        return ur_ik.nearest_within_limits(solutions, seed, self.lower, self.upper)

    def ik_tray(self, pose: np.ndarray, frame: str = "base", seed: ArrayLike | None = None) -> np.ndarray:
        """Every IK solution placing the `tray` frame at `pose`, nearest `seed` first (k x 6)."""
        tool0_pose = pose_in_base(pose, frame) @ np.linalg.inv(self._tray_in_tool0)
        return self.ik_tool0(tool0_pose, "base", seed)

    def ik_tray_nearest(self, pose: np.ndarray, frame: str = "base", seed: ArrayLike | None = None) -> np.ndarray:
        """The IK solution for the tray pose nearest `seed`; raises UnreachablePose if none."""
        solutions = self.ik_tray(pose, frame, seed)
        if len(solutions) == 0:
            position = np.round(pose_in_base(pose, frame)[:3, 3], 4).tolist()
            raise UnreachablePose(
                f"tray pose at {position} m in base is out of reach of the {self.config.name} within its joint limits"
            )
        return solutions[0]


def pose_matrix(position: ArrayLike, quaternion_xyzw: ArrayLike) -> np.ndarray:
    """4x4 pose from a position (m) and a unit quaternion (x, y, z, w)."""
    x, y, z, w = (float(v) for v in quaternion_xyzw)
    pose = np.eye(4)
    pose[:3, :3] = pin.Quaternion(w, x, y, z).toRotationMatrix()
    pose[:3, 3] = np.asarray(position, dtype=float)
    return pose


def level_tray_pose(position: ArrayLike, yaw: float = 0.0) -> np.ndarray:
    """A tray pose with the tray level (normal along +z) at `position`, turned by `yaw` about z."""
    pose = np.eye(4)
    c, s = math.cos(yaw), math.sin(yaw)
    pose[:3, :3] = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    pose[:3, 3] = np.asarray(position, dtype=float)
    return pose
