"""The paper's static friction measurement: tilt the tray until the object slides."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import TrayRobot
from tray_transport.physics.friction import friction_margin


def measure_static_friction(slides_at: Callable[[float], bool], step: float = 0.01, max_tilt: float = 1.5) -> float:
    """The paper's one-shot measurement: tilt by `step` rad until the object first slides.

    `slides_at(theta)` tilts the tray statically to theta (rad) and says whether the object
    slides. Returns mu_s = tan(theta_min); raises ValueError if nothing slides by `max_tilt`.
    """
    for k in range(1, int(math.floor(max_tilt / step)) + 1):
        theta = k * step
        if slides_at(theta):
            return math.tan(theta)
    raise ValueError(f"the object did not slide on a tray tilted up to {max_tilt} rad")


def cone_tilt_slides(robot: TrayRobot, q_level: np.ndarray, obj: TransportedObject) -> Callable[[float], bool]:
    """slides_at(theta) for a tray held still, tilted by theta about its x axis from q_level.

    The tilt is made by the IK (tray origin fixed) and judged by the Coulomb cone at the
    object's centroid with the arm at rest: only gravity acts.
    """
    level_pose = robot.tray_pose(q_level)
    zeros = np.zeros((1, 6))

    def slides_at(theta: float) -> bool:
        tilt = np.eye(4)
        tilt[1:3, 1:3] = [[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]]
        q = robot.ik_tray_nearest(level_pose @ tilt, seed=q_level)
        margin, _ = friction_margin(robot, q[None, :], zeros, zeros, [obj.centroid], [obj.mu_s])
        return bool(margin[0, 0] < 0.0)

    return slides_at
