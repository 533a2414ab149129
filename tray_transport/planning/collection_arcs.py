"""Collection motions of the planner's own kind: time-optimal transports at a constant friction scale.

A collection arc (data.collection.ArcSettings) is the transport the planner would make for one
object with alpha held at `level` at every speed: the Coulomb cone of mu_s * level. Fast parts
of it then ask about level * mu_s of the object, so the object slides where the vibration has
brought alpha_true(v) below level, at the tray speeds transports reach (a lower level: faster).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import level_tray_pose
from tray_transport.model.trajectory import JointTrajectoryData
from tray_transport.planning.request import TransportRequest, build_problem
from tray_transport.planning.time_search import TransportPlanner


class ArcNotPlanned(RuntimeError):
    """The planner found no collection arc; the message says why."""


def constant_alpha_arc(
    planner: TransportPlanner, q_start: np.ndarray, goal_position: ArrayLike, reference: TransportedObject
) -> JointTrajectoryData:
    """The planner's fastest transport from the arm at rest at q_start (rad) to the level tray at
    goal_position (m, `base`) with `reference` on the tray under Coulomb friction (give it mu_s * level:
    data.collection.ArcSettings.reference). Points 1..H at the controller's times; ArcNotPlanned if none."""
    q_start = np.asarray(q_start, dtype=float)
    request = TransportRequest(level_tray_pose(goal_position), "base", [reference], "coulomb", 0.0)
    problem = build_problem(request, planner.robot, q_start, q_start, {}, None)
    result = planner.plan(problem)
    if not result.success:
        raise ArcNotPlanned(f"no collection arc to {tuple(goal_position)} for {reference.name}: {result.message}")
    return result.trajectory(planner.robot.joint_names)
