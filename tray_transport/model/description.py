"""The robot description: a UR arm with a round tray, from DH parameters in config.

`RobotConfig.load()` reads config/ur5e.yaml (or any UR family member written the same way);
`urdf_xml()` writes a URDF whose frames are those of ur_description (`base_link`, `base`,
`flange`, `tool0`) plus `tray_base` and `tray`. The link frames follow the DH convention,
so the URDF and the analytic IK share one set of numbers.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
import yaml

from tray_transport.resources import DEFAULT_ROBOT_CONFIG, DEFAULT_URDF

UR_JOINT_NAMES = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
# Joint angles (rad) of the paper's start pose, (0.75, 0.30, 0.20) m in `base` with the tray
# level and the elbow up (IK of config/ur5e.yaml): the mock arm's default start and the
# planner's IK preference before any joint state arrives.
PAPER_START_POSITIONS = (
    0.546285941063,
    -2.754598512938,
    -1.073191296564,
    -0.884599170883,
    -1.570796326795,
    -2.117082267858,
)

# ur_description's link names, one per joint in chain order.
UR_LINK_NAMES = (
    "shoulder_link",
    "upper_arm_link",
    "forearm_link",
    "wrist_1_link",
    "wrist_2_link",
    "wrist_3_link",
)


@dataclasses.dataclass(frozen=True)
class DH:
    """Standard DH parameters of a 6-joint UR arm: lengths in m, angles in rad."""

    a: tuple[float, ...]
    d: tuple[float, ...]
    alpha: tuple[float, ...]


@dataclasses.dataclass(frozen=True)
class LinkInertia:
    """Mass (kg), centre of mass (m, link frame) and inertia about it (kg m^2)."""

    name: str
    mass: float
    com: tuple[float, float, float]
    inertia_rpy: tuple[float, float, float]
    inertia: tuple[float, float, float, float, float, float]  # ixx ixy ixz iyy iyz izz


@dataclasses.dataclass(frozen=True)
class TrayGeometry:
    """The round tray: diameter, thickness and mount offset in m, mass in kg."""

    diameter: float = 0.30
    thickness: float = 0.006
    mount_offset: float = 0.02
    mass: float = 0.40

    @property
    def radius(self) -> float:
        return 0.5 * self.diameter

    @property
    def tool0_to_tray(self) -> float:
        """Distance from tool0 to the tray's top surface along tool0's z, m."""
        return self.mount_offset + self.thickness


@dataclasses.dataclass(frozen=True)
class RobotConfig:
    """Everything the URDF, the Pinocchio model and the IK need to know about the arm."""

    name: str
    joint_names: tuple[str, ...]
    dh: DH
    position_lower: np.ndarray
    position_upper: np.ndarray
    velocity_limit: np.ndarray
    effort_limit: np.ndarray
    links: tuple[LinkInertia, ...]
    tray: TrayGeometry

    @classmethod
    def load(cls, path: str | Path = DEFAULT_ROBOT_CONFIG) -> RobotConfig:
        with open(path, encoding="utf-8") as stream:
            return cls.from_dict(yaml.safe_load(stream))

    @classmethod
    def from_dict(cls, raw: dict) -> RobotConfig:
        robot = raw["robot"]
        dh = DH(*(tuple(float(x) for x in robot["dh"][key]) for key in ("a", "d", "alpha")))
        if not all(len(v) == 6 for v in (dh.a, dh.d, dh.alpha)):
            raise ValueError("DH parameters must list 6 values each for a, d and alpha")
        if dh.a[5] != 0.0 or dh.alpha[5] != 0.0:
            raise ValueError("a UR arm ends in tool0 with a6 = alpha6 = 0")
        links = tuple(
            LinkInertia(
                name=link["name"],
                mass=float(link["mass"]),
                com=tuple(float(x) for x in link["com"]),
                inertia_rpy=tuple(float(x) for x in link.get("inertia_rpy", (0.0, 0.0, 0.0))),
                inertia=tuple(float(x) for x in link["inertia"]),
            )
            for link in robot["links"]
        )
        return cls(
            name=robot["name"],
            joint_names=tuple(robot.get("joint_names", UR_JOINT_NAMES)),
            dh=dh,
            position_lower=np.array(robot["position_lower"], dtype=float),
            position_upper=np.array(robot["position_upper"], dtype=float),
            velocity_limit=np.array(robot["velocity_limit"], dtype=float),
            effort_limit=np.array(robot["effort_limit"], dtype=float),
            links=links,
            tray=TrayGeometry(**raw.get("tray", {})),
        )


def _fmt(values) -> str:
    return " ".join(repr(float(v)) for v in values)


# Radius (m) of the drawn housing of each joint and of the tube to the next: about a UR5e's
# (its base, shoulder and elbow drives are larger than its wrists'). Drawn only, for RViz and
# Foxglove (ur_description's meshes are not on the registries); the dynamics use `links`.
VISUAL_RADII = (0.06, 0.06, 0.05, 0.045, 0.045, 0.045)


def _cylinder(start, end, radius: float) -> list[str]:
    """A <visual> cylinder from `start` to `end` (m, in the link's frame); none if they coincide.

    A URDF cylinder lies along its origin's z: the origin is the midpoint, turned by
    rpy = (0, pitch, yaw), which takes z to the direction (cos yaw sin pitch, sin yaw sin pitch, cos pitch).
    """
    start, end = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    axis = end - start
    length = float(np.linalg.norm(axis))
    if length < 1e-9:
        return []
    x, y, z = axis / length
    rpy = (0.0, math.acos(max(-1.0, min(1.0, z))), math.atan2(y, x))
    return [
        "    <visual>",
        f'      <origin xyz="{_fmt(0.5 * (start + end))}" rpy="{_fmt(rpy)}"/>',
        f'      <geometry><cylinder radius="{radius!r}" length="{length!r}"/></geometry>',
        "    </visual>",
    ]


def _link_visuals(config: RobotConfig, index: int) -> list[str]:
    """Link `index` drawn as its joint's housing (along the joint axis, its z) and the tubes to the next
    joint's origin: along x by a_i, then along the turned z by d_{i+1} (the DH offsets, _joint_origin)."""
    radius = VISUAL_RADII[index]
    lines = _cylinder((0.0, 0.0, -1.2 * radius), (0.0, 0.0, 1.2 * radius), radius)
    if index + 1 < len(config.links):
        corner = (config.dh.a[index], 0.0, 0.0)
        lines += _cylinder((0.0, 0.0, 0.0), corner, 0.8 * radius)
        lines += _cylinder(corner, _joint_origin(config, index + 1)[0], 0.8 * VISUAL_RADII[index + 1])
    return lines


def _joint_origin(config: RobotConfig, index: int) -> tuple[tuple[float, float, float], tuple]:
    """Origin of joint `index` in the parent link frame: Tx(a_{i-1}) Rx(alpha_{i-1}) Tz(d_i).

    With the joint's rotation Rz(q_i) (which commutes with Tz(d_i)) this reproduces the
    standard DH product prod_i Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i), with ur_description's
    link frames (for example shoulder_link at height d1, wrist_2 offset by -d5 along y).
    """
    a_prev = config.dh.a[index - 1] if index > 0 else 0.0
    alpha_prev = config.dh.alpha[index - 1] if index > 0 else 0.0
    d = config.dh.d[index]
    xyz = (a_prev, -math.sin(alpha_prev) * d, math.cos(alpha_prev) * d)
    return xyz, (alpha_prev, 0.0, 0.0)


def urdf_xml(config: RobotConfig) -> str:
    """The URDF of the arm and its tray, as a string."""
    tray = config.tray
    lines = [
        '<?xml version="1.0"?>',
        f"<!-- Generated by `tray-transport urdf` from the {config.name} robot config; do not edit. -->",
        f"<robot name={quoteattr(config.name + '_tray')}>",
        '  <link name="base_link"/>',
        '  <link name="base_link_inertia">',
        # The base: a column from the mounting plate to the shoulder joint (height d1).
        *_cylinder((0.0, 0.0, 0.0), _joint_origin(config, 0)[0], VISUAL_RADII[0]),
        "  </link>",
        '  <joint name="base_link-base_link_inertia" type="fixed">',
        '    <parent link="base_link"/><child link="base_link_inertia"/>',
        f'    <origin xyz="0 0 0" rpy="0 0 {math.pi!r}"/>',
        "  </joint>",
    ]
    parent = "base_link_inertia"
    for index, (joint, link) in enumerate(zip(config.joint_names, config.links)):
        xyz, rpy = _joint_origin(config, index)
        lines += [
            f'  <link name="{link.name}">',
            "    <inertial>",
            f'      <origin xyz="{_fmt(link.com)}" rpy="{_fmt(link.inertia_rpy)}"/>',
            f'      <mass value="{link.mass!r}"/>',
            '      <inertia ixx="{}" ixy="{}" ixz="{}" iyy="{}" iyz="{}" izz="{}"/>'.format(*link.inertia),
            "    </inertial>",
            *_link_visuals(config, index),
            "  </link>",
            f'  <joint name="{joint}" type="revolute">',
            f'    <parent link="{parent}"/><child link="{link.name}"/>',
            f'    <origin xyz="{_fmt(xyz)}" rpy="{_fmt(rpy)}"/>',
            '    <axis xyz="0 0 1"/>',
            f'    <limit lower="{float(config.position_lower[index])!r}" '
            f'upper="{float(config.position_upper[index])!r}" '
            f'effort="{float(config.effort_limit[index])!r}" '
            f'velocity="{float(config.velocity_limit[index])!r}"/>',
            "  </joint>",
        ]
        parent = link.name
    # DH frame 6 is tool0 (UR arms have a6 = alpha6 = 0); ur_description reaches it
    # through `flange` (x along the flange normal) and two fixed turns that cancel.
    half_pi = math.pi / 2
    disc_inertia_xy = tray.mass * (3 * tray.radius**2 + tray.thickness**2) / 12
    disc_inertia_z = tray.mass * tray.radius**2 / 2
    lines += [
        '  <link name="base"/>',
        '  <joint name="base_link-base_fixed_joint" type="fixed">',
        '    <parent link="base_link"/><child link="base"/>',
        f'    <origin xyz="0 0 0" rpy="0 0 {math.pi!r}"/>',
        "  </joint>",
        '  <link name="flange"/>',
        '  <joint name="wrist_3-flange" type="fixed">',
        f'    <parent link="{parent}"/><child link="flange"/>',
        f'    <origin xyz="0 0 0" rpy="0 {-half_pi!r} {-half_pi!r}"/>',
        "  </joint>",
        '  <link name="tool0"/>',
        '  <joint name="flange-tool0" type="fixed">',
        '    <parent link="flange"/><child link="tool0"/>',
        f'    <origin xyz="0 0 0" rpy="{half_pi!r} 0 {half_pi!r}"/>',
        "  </joint>",
        '  <link name="tray_base">',
        "    <inertial>",
        f'      <origin xyz="0 0 {0.5 * tray.thickness!r}" rpy="0 0 0"/>',
        f'      <mass value="{tray.mass!r}"/>',
        f'      <inertia ixx="{disc_inertia_xy!r}" ixy="0" ixz="0" iyy="{disc_inertia_xy!r}" iyz="0" '
        f'izz="{disc_inertia_z!r}"/>',
        "    </inertial>",
        "    <visual>",
        f'      <origin xyz="0 0 {0.5 * tray.thickness!r}" rpy="0 0 0"/>',
        f'      <geometry><cylinder radius="{tray.radius!r}" length="{tray.thickness!r}"/></geometry>',
        "    </visual>",
        "  </link>",
        '  <joint name="tool0-tray_base" type="fixed">',
        '    <parent link="tool0"/><child link="tray_base"/>',
        f'    <origin xyz="0 0 {tray.mount_offset!r}" rpy="0 0 0"/>',
        "  </joint>",
        '  <link name="tray"/>',
        '  <joint name="tray_base-tray" type="fixed">',
        '    <parent link="tray_base"/><child link="tray"/>',
        f'    <origin xyz="0 0 {tray.thickness!r}" rpy="0 0 0"/>',
        "  </joint>",
        "</robot>",
    ]
    return "\n".join(lines) + "\n"


def write_urdf(config_path: str | Path = DEFAULT_ROBOT_CONFIG, out_path: str | Path = DEFAULT_URDF) -> Path:
    """Regenerate the URDF file from the robot config; returns the path written."""
    out_path = Path(out_path)
    out_path.write_text(urdf_xml(RobotConfig.load(config_path)), encoding="utf-8")
    return out_path
