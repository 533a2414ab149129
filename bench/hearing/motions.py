"""Motions for the hearing benchmark: collection lines, random Ruckig lines and planner transports.

Three kinds, each a rest-to-rest joint trajectory from a start state at rest:
- `collection_line`: the collection grid of config/collection.yaml (16 a_lim x j_lim settings on the
  paper's 0.5 m line, out and back);
- `random_line`: a Ruckig line between random level tray poses, random yaw, a_lim 0.8-3.0 m/s^2,
  j_lim 1.5-15 m/s^3 (tray_transport.data.collection);
- `planner_arc`: tray_transport.planning.time_search.TransportPlanner between random level tray poses with one
  object planned with the Coulomb cone at mu_plan (the planner tilts and turns the tray on the way).

Motions are cached under `cache/` (one .npz each, keyed by the set's name and seed), since the
planner takes about a second a plan on the shared machine. Positions in `base`, m; joints in rad.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from tray_transport.data.collection import CollectionGrid, line_joint_trajectory, straight_line_profile
from tray_transport.model.description import PAPER_START_POSITIONS
from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import TrayRobot, level_tray_pose
from tray_transport.model.trajectory import JointTrajectoryData
from tray_transport.model.ur_ik import UnreachablePose
from tray_transport.resources import CONFIG_DIR

CACHE_DIR = Path(__file__).resolve().parent / "cache"


@dataclasses.dataclass
class Motion:
    """One benchmark motion: the executed joint trajectory from rest (t = 0 at the motion start)."""

    name: str
    kind: str  # 'collection_line', 'random_line' or 'planner_arc'
    executed: JointTrajectoryData  # first point at t = 0: the start state at rest
    info: dict  # what made it: endpoints, limits, mu_plan, ...

    @property
    def duration(self) -> float:
        return self.executed.duration


def _save(path: Path, motion: Motion) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_suffix(".tmp")
    with open(temporary, "wb") as stream:
        np.savez(
            stream,
            times=motion.executed.times,
            positions=motion.executed.positions,
            velocities=motion.executed.velocities,
            accelerations=motion.executed.accelerations,
            meta=json.dumps(
                {
                    "name": motion.name,
                    "kind": motion.kind,
                    "info": motion.info,
                    "joint_names": list(motion.executed.joint_names),
                }
            ),
        )
    temporary.rename(path)


def _load(path: Path) -> Motion:
    with np.load(path) as data:
        meta = json.loads(str(data["meta"]))
        executed = JointTrajectoryData(
            tuple(meta["joint_names"]), data["times"], data["positions"], data["velocities"], data["accelerations"]
        )
    return Motion(meta["name"], meta["kind"], executed, meta["info"])


def _from_rest(trajectory: JointTrajectoryData, q_start: np.ndarray) -> JointTrajectoryData:
    return trajectory.with_start_state(q_start)


def collection_lines(robot: TrayRobot) -> list[Motion]:
    """Every setting of config/collection.yaml, out and back (32 motions)."""
    grid = CollectionGrid.load(CONFIG_DIR / "collection.yaml")
    seed = np.array(PAPER_START_POSITIONS)
    motions = []
    for a_lim, j_lim in grid.settings():
        for direction in ("out", "back"):
            start, goal = grid.endpoints(direction)
            profile = straight_line_profile(start, goal, a_lim, j_lim)
            trajectory = line_joint_trajectory(robot, profile, seed, grid.yaw)
            q_start = robot.ik_tray_nearest(level_tray_pose(profile.positions[0], grid.yaw), seed=seed)
            motions.append(
                Motion(
                    f"grid_a{a_lim:g}_j{j_lim:g}_{direction}",
                    "collection_line",
                    _from_rest(trajectory, q_start),
                    {"a_lim": a_lim, "j_lim": j_lim, "start": list(start), "goal": list(goal)},
                )
            )
    return motions


def _random_position(rng: np.random.Generator) -> np.ndarray:
    """A tray position in front of the arm, `base` frame (m)."""
    radius, angle, height = (
        rng.uniform(0.40, 0.75),
        rng.uniform(math.radians(20), math.radians(160)),
        rng.uniform(0.1, 0.35),
    )
    return np.array([radius * math.cos(angle), radius * math.sin(angle), height])


def _reachable(robot: TrayRobot, position, yaw, seed) -> np.ndarray | None:
    try:
        return robot.ik_tray_nearest(level_tray_pose(position, yaw), seed=seed)
    except UnreachablePose:
        return None


def random_lines(robot: TrayRobot, count: int, seed: int) -> list[Motion]:
    """Ruckig lines between random level poses (0.25-0.7 m long), random yaw and limits."""
    rng = np.random.default_rng(seed)
    ik_seed = np.array(PAPER_START_POSITIONS)
    motions = []
    while len(motions) < count:
        start, goal = _random_position(rng), _random_position(rng)
        goal[2] = start[2]  # horizontal, as the collection
        length = float(np.linalg.norm(goal - start))
        if not 0.25 <= length <= 0.7:
            continue
        yaw = float(rng.uniform(-math.pi, math.pi))
        a_lim, j_lim = float(rng.uniform(0.8, 3.0)), float(rng.uniform(1.5, 15.0))
        q_start = _reachable(robot, start, yaw, ik_seed)
        if q_start is None or _reachable(robot, goal, yaw, q_start) is None:
            continue
        try:
            profile = straight_line_profile(start, goal, a_lim, j_lim)
            trajectory = line_joint_trajectory(robot, profile, q_start, yaw)
        except (UnreachablePose, ValueError):
            continue
        executed = _from_rest(trajectory, q_start)
        if np.abs(np.diff(executed.positions, axis=0)).max() > 0.2 or np.abs(executed.velocities).max() > math.pi:
            continue  # an IK branch switch or too fast a wrist near a singularity
        motions.append(
            Motion(
                f"line_s{seed}_{len(motions)}",
                "random_line",
                executed,
                {"a_lim": a_lim, "j_lim": j_lim, "start": start.tolist(), "goal": goal.tolist(), "yaw": yaw},
            )
        )
    return motions


def planner_arcs(robot: TrayRobot, count: int, seed: int, max_planning_time: float = 4.0) -> list[Motion]:
    """TransportPlanner motions between random level poses, one object planned at mu_plan 0.17-0.40."""
    from tray_transport.planning.problem import TransportProblem
    from tray_transport.planning.settings import PlannerSettings
    from tray_transport.planning.time_search import TransportPlanner

    rng = np.random.default_rng(seed)
    planner = TransportPlanner(robot, PlannerSettings(max_planning_time=max_planning_time))
    ik_seed = np.array(PAPER_START_POSITIONS)
    motions = []
    attempts = 0
    while len(motions) < count and attempts < 20 * count:
        attempts += 1
        start, goal = _random_position(rng), _random_position(rng)
        if not 0.3 <= np.linalg.norm(goal - start) <= 0.9:
            continue
        start_yaw, goal_yaw = (float(rng.uniform(-math.pi, math.pi)) for _ in range(2))
        q_start = _reachable(robot, start, start_yaw, ik_seed)
        q_goal = None if q_start is None else _reachable(robot, goal, goal_yaw, q_start)
        if q_goal is None:
            continue
        mu_plan = float(rng.uniform(0.17, 0.40))
        centroid = (float(rng.uniform(-0.06, 0.06)), float(rng.uniform(-0.06, 0.06)), float(rng.uniform(0.02, 0.05)))
        result = planner.plan(TransportProblem(q_start, q_goal, [TransportedObject("planned", centroid, mu_plan)]))
        if not result.success:
            continue
        executed = _from_rest(result.trajectory(robot.joint_names), q_start)
        motions.append(
            Motion(
                f"arc_s{seed}_{len(motions)}",
                "planner_arc",
                executed,
                {
                    "start": start.tolist(),
                    "goal": goal.tolist(),
                    "start_yaw": start_yaw,
                    "goal_yaw": goal_yaw,
                    "mu_plan": mu_plan,
                    "centroid": list(centroid),
                    "duration": result.duration,
                },
            )
        )
    return motions


def motion_set(
    name: str, robot: TrayRobot | None = None, lines: int = 0, arcs: int = 0, seed: int = 0, with_grid: bool = False
) -> list[Motion]:
    """A cached set of motions: the collection grid (optional), `lines` random lines and `arcs` planner motions."""
    folder = CACHE_DIR / f"{name}_g{int(with_grid)}_l{lines}_a{arcs}_s{seed}"
    if folder.is_dir() and (folder / "complete").exists():
        return [_load(p) for p in sorted(folder.glob("*.npz"))]
    robot = robot or TrayRobot()
    motions = (collection_lines(robot) if with_grid else []) + random_lines(robot, lines, seed)
    motions += planner_arcs(robot, arcs, seed + 1000)
    for k, motion in enumerate(motions):
        _save(folder / f"{k:04d}_{motion.name}.npz", motion)
    (folder / "complete").write_text("")
    return motions
