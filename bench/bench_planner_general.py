"""Benchmark: the transport planner on general tasks, each beside TOPP-RA on its level line in the same run.

Tasks (seeded, `general_tasks`): start and goal anywhere in the reachable workspace (both sides of
the base, tray at z 0.05-0.5 m in `base`, 0.25-1.0 m apart, some lines passing within 0.25 m of
the base axis), the tray level at both ends with a yaw change of 0-180 deg, 1-4 objects up to
0.10 m off the tray centre with mu_s 0.12-0.40 each, start and goal poses given in `base` or
`base_link`. Each task goes through the request checks of a /plan_transport call
(`transport_request.build_problem`: frames, IK nearest the node's seed, objects, friction at
rest) and is kept only if the straight line between its poses with the tray level (yaw
interpolated linearly) has a continuous IK chain that starts at the request's start
configuration and ends at its goal configuration: then TOPP-RA solves the same task. Beside them
the paper's task (cube at the centre, mu_s 0.17 / 0.21 / 0.30) and fixed-duration variants (the
paper's AS ablations: the planner asked for a given duration, here 1.2 times TOPP-RA's).

For every task and repeat, interleaved in rotating order: TOPP-RA (seidel, 201 grid points, the
planner's joint velocity and acceleration limits, every object's Coulomb cone as an inscribed
16-gon and a.n >= 0) on the level line, and each planner given with --planner. Recorded per
solve: wall and CPU time (time.process_time: this process only), the planner's QPs, SQP
iterations and search steps, the duration against TOPP-RA's and against the level-tray bound
2 sqrt(d / (mu_min g)), and an independent check of what the controller executes (the JTC's
quintic through the returned points from the start at rest, sampled at 500 Hz: exact Coulomb
margin and a.n of every object, joint position / velocity / acceleration limits with
`trajectory.check_motion`, acceleration and jerk to 1e-4 of their limits, endpoints against the
requested poses, tray tilt at both ends).
The load average is recorded per task. BLAS runs on one thread, as in planner_node.

Summary per planner over the time-optimal general tasks: median / p90 / p95 / max of the
per-task median wall time, the per-task ratio to the same task's TOPP-RA solve (median and
p95), p95 / median, and the durations against the first planner's (the baseline, same run).

Run:  .venv/bin/python bench/bench_planner_general.py [--quick] [--planner MODULE_OR_FILE ...]
      [--repeats 3] [--background-load N]
Writes bench/results/planner_general.json (--quick: planner_general_quick.json; --out PATH).
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import importlib
import importlib.util
import json
import math
import multiprocessing
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

for variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(variable, "1")

import numpy as np  # noqa: E402
import threadpoolctl  # noqa: E402
import toppra  # noqa: E402
import toppra.algorithm  # noqa: E402
import toppra.constraint  # noqa: E402

from tray_transport.model.description import PAPER_START_POSITIONS  # noqa: E402
from tray_transport.model.objects import TransportedObject  # noqa: E402
from tray_transport.model.robot import FRAMES, TrayRobot, UnreachablePose, level_tray_pose, pose_from_base  # noqa: E402
from tray_transport.model.trajectory import TrajectoryRejected, check_motion, sample, validate  # noqa: E402
from tray_transport.physics.friction import STANDARD_GRAVITY, FrictionModel, contact_terms  # noqa: E402
from tray_transport.physics.inertial import inertial_kinematics  # noqa: E402
from tray_transport.planning.request import RequestError, TransportRequest, build_problem  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
RESULTS_DIR = Path(__file__).resolve().parent / "results"
PAPER_START, PAPER_GOAL = np.array([0.75, 0.30, 0.20]), np.array([0.15, 0.80, 0.20])
PAPER_MU_S = (0.17, 0.21, 0.30)
GRID_POINTS = 201  # TOPP-RA's grid along the line
POLYGON_SIDES = 16  # the friction cone as an inscribed polygon for TOPP-RA
LINE_IK_MAX_STEP = 0.3  # rad between consecutive grid points: more is a jump between IK branches
FIXED_DURATION_FACTOR = 1.2  # fixed-duration variants: this times TOPP-RA's duration of the task
CHECK_RATE = 500.0  # Hz
# The planner meets its acceleration and jerk rows to its QP's tolerance (1e-5 of the limit in its
# scaled variables): those limits are checked to 1e-4 of the limit, positions and velocities exactly.
LIMIT_TOLERANCE = 1e-4
# TOPP-RA's variants: "toppra" with every object's cone; "toppra_single_cone" with one (single_cone), as the
# issue measured it on the paper's cube (about 0.024 s): the targets' reference.
TOPPRA_VARIANTS = ("toppra", "toppra_single_cone")
CHECK_CHUNK = 100  # states per Pinocchio pass of the independent check (physics.inertial batches 150 and more)
NEAR_BASE = 0.25  # m: a line passing closer than this to the base z axis counts as near the base


@dataclasses.dataclass
class Task:
    """A transport: poses in `base` (m, rad yaw), the frames the request gives them in, objects."""

    name: str
    kind: str  # 'general', 'near_base', 'paper'
    start: np.ndarray
    goal: np.ndarray
    start_yaw: float
    goal_yaw: float
    start_frame: str
    goal_frame: str
    objects: list[TransportedObject]
    friction: str = "coulomb"
    duration: float = 0.0  # s, 0: time-optimal
    ik_seed: tuple = PAPER_START_POSITIONS

    @property
    def distance(self) -> float:
        return float(np.linalg.norm(self.goal - self.start))

    def line_pose(self, s: float) -> np.ndarray:
        """The level tray pose (in `base`) a fraction s along the straight line, yaw interpolated."""
        yaw = self.start_yaw + s * (self.goal_yaw - self.start_yaw)
        return level_tray_pose(self.start + s * (self.goal - self.start), yaw)

    def request(self) -> TransportRequest:
        return TransportRequest(
            goal_pose=pose_from_base(level_tray_pose(self.goal, self.goal_yaw), self.goal_frame),
            goal_frame=self.goal_frame,
            objects=list(self.objects),
            friction_model=self.friction,
            duration=self.duration,
            start_pose=pose_from_base(level_tray_pose(self.start, self.start_yaw), self.start_frame),
            start_frame=self.start_frame,
        )

    def describe(self) -> dict:
        return {
            "name": self.name,
            "kind": self.kind,
            "start_base_m": np.round(self.start, 4).tolist(),
            "goal_base_m": np.round(self.goal, 4).tolist(),
            "yaw_change_deg": round(math.degrees(abs(self.goal_yaw - self.start_yaw)), 1),
            "frames": [self.start_frame, self.goal_frame],
            "distance_m": round(self.distance, 4),
            "line_min_distance_to_base_axis_m": round(line_distance_to_axis(self.start, self.goal), 4),
            "objects": [{"centroid_m": list(np.round(o.centroid, 4)), "mu_s": round(o.mu_s, 3)} for o in self.objects],
            "friction": self.friction,
            "duration_s": round(self.duration, 4),
        }


def line_distance_to_axis(start: np.ndarray, goal: np.ndarray) -> float:
    """Horizontal distance (m) of the segment start-goal from the base z axis."""
    a, b = start[:2], goal[:2]
    direction = b - a
    length_sq = float(direction @ direction)
    s = 0.0 if length_sq == 0.0 else float(np.clip(-(a @ direction) / length_sq, 0.0, 1.0))
    return float(np.linalg.norm(a + s * direction))


def level_line_configurations(robot: TrayRobot, task: Task, q_start: np.ndarray) -> np.ndarray:
    """IK along the level line from q_start (GRID_POINTS x 6); UnreachablePose or ValueError if broken."""
    seed, configurations = q_start, []
    for s in np.linspace(0.0, 1.0, GRID_POINTS):
        q = robot.ik_tray_nearest(task.line_pose(s), seed=seed)
        if np.max(np.abs(q - seed)) > LINE_IK_MAX_STEP:
            raise ValueError(f"the IK jumps by {np.max(np.abs(q - seed)):.2f} rad at s = {s:.3f}")
        configurations.append(q)
        seed = q
    return np.array(configurations)


def _random_objects(rng: np.random.Generator) -> list[TransportedObject]:
    objects = []
    for i in range(int(rng.integers(1, 5))):
        radius, angle = 0.10 * math.sqrt(rng.uniform()), rng.uniform(-math.pi, math.pi)
        centroid = (radius * math.cos(angle), radius * math.sin(angle), rng.uniform(0.02, 0.05))
        objects.append(TransportedObject(f"object{i}", centroid, float(rng.uniform(0.12, 0.40))))
    return objects


def _random_line(rng: np.random.Generator, near_base: bool) -> tuple[np.ndarray, np.ndarray]:
    if near_base:
        # The line's closest point to the axis at 0.12-0.25 m, the ends at least 0.3 m out.
        rho, psi = rng.uniform(0.12, NEAR_BASE), rng.uniform(-math.pi, math.pi)
        closest = rho * np.array([math.cos(psi), math.sin(psi)])
        along = np.array([-math.sin(psi), math.cos(psi)])
        reach_out = math.sqrt(max(0.3**2 - rho**2, 0.0))
        t_start, t_goal = rng.uniform(reach_out, 0.5), rng.uniform(reach_out, 0.5)
        z_start, z_goal = rng.uniform(0.05, 0.5), rng.uniform(0.05, 0.5)
        start = np.append(closest - t_start * along, z_start)
        goal = np.append(closest + t_goal * along, z_goal)
        return start, goal
    radius, angle = rng.uniform(0.25, 0.80), rng.uniform(-math.pi, math.pi)
    start = np.array([radius * math.cos(angle), radius * math.sin(angle), rng.uniform(0.05, 0.5)])
    distance = rng.uniform(0.25, 1.0)
    z_goal = float(np.clip(start[2] + rng.uniform(-0.45, 0.45), 0.05, 0.5))
    horizontal = math.sqrt(max(distance**2 - (z_goal - start[2]) ** 2, 0.0))
    heading = rng.uniform(-math.pi, math.pi)
    goal = np.array([start[0] + horizontal * math.cos(heading), start[1] + horizontal * math.sin(heading), z_goal])
    return start, goal


def general_tasks(robot: TrayRobot, count: int, seed: int, near_base_share: float = 0.2):
    """`count` accepted tasks (seeded) and the reasons candidates were turned down (counts)."""
    rng = np.random.default_rng(seed)
    tasks, rejected = [], {}
    near_base_wanted = max(1, round(near_base_share * count))
    while len(tasks) < count:
        near_base = sum(t.kind == "near_base" for t in tasks) < near_base_wanted and len(tasks) % 5 == 2
        start, goal = _random_line(rng, near_base)
        start_yaw = rng.uniform(-math.pi, math.pi)
        goal_yaw = start_yaw + rng.choice([-1.0, 1.0]) * rng.uniform(0.0, math.pi)
        frames = rng.choice(FRAMES, size=2)
        objects = _random_objects(rng)
        distance = float(np.linalg.norm(goal - start))
        reason = None
        if not (0.25 <= distance <= 1.0 and 0.05 <= start[2] <= 0.5 and 0.05 <= goal[2] <= 0.5):
            reason = "outside the task ranges"
        task = Task(
            f"general{len(tasks):02d}",
            "near_base" if near_base else "general",
            start,
            goal,
            float(start_yaw),
            float(goal_yaw),
            str(frames[0]),
            str(frames[1]),
            objects,
        )
        if reason is None:
            reason = _turned_down(robot, task)
        if reason is None:
            if near_base and line_distance_to_axis(start, goal) >= NEAR_BASE:
                task.kind = "general"
            tasks.append(task)
        else:
            rejected[reason] = rejected.get(reason, 0) + 1
    return tasks, rejected


def _turned_down(robot: TrayRobot, task: Task) -> str | None:
    """Why a candidate task is not used (None: it is)."""
    try:
        problem = build_problem(task.request(), robot, None, np.array(task.ik_seed), {}, None)
    except RequestError as error:
        return "request refused: " + str(error).split(":")[0]
    try:
        line = level_line_configurations(robot, task, problem.q_start)
    except UnreachablePose:
        return "level line out of reach"
    except ValueError:
        return "level line IK jumps between branches"
    if np.max(np.abs(line[-1] - problem.q_goal)) > 1e-6:
        return "level line ends at another goal configuration"
    return None


def paper_tasks() -> list[Task]:
    return [
        Task(
            f"paper_cube_mu{mu_s:.2f}",
            "paper",
            PAPER_START,
            PAPER_GOAL,
            0.0,
            0.0,
            "base",
            "base",
            [TransportedObject("cube", (0.0, 0.0, 0.025), mu_s)],
            ik_seed=(0.55, -2.75, -1.07, -0.88, -1.57, -2.1),
        )
        for mu_s in PAPER_MU_S
    ]


# TOPP-RA on the level line ------------------------------------------------------------------
def single_cone(objects: list[TransportedObject]) -> list[TransportedObject]:
    """The object TOPP-RA's single-cone variant keeps: the smallest mu_s (the first of equals)."""
    return [min(objects, key=lambda o: o.mu_s)]


def toppra_level_line(robot: TrayRobot, settings, line: np.ndarray, objects) -> dict:
    """TOPP-RA along the level line's IK chain: joint limits, each object's cone as a 16-gon, a.n >= 0.

    Timed: constructing the instance and computing the trajectory (the IK chain is given). With
    single_cone(objects), one friction constraint as in the issue's measurement (the paper's cube).
    """
    grid = np.linspace(0.0, 1.0, GRID_POINTS)
    path = toppra.SplineInterpolator(grid, line)
    n = line.shape[1]
    velocity = toppra.constraint.JointVelocityConstraint(
        np.column_stack([-robot.velocity_limit, robot.velocity_limit]) * settings.velocity_scale
    )
    acceleration = toppra.constraint.JointAccelerationConstraint(
        np.column_stack([-np.ones(n), np.ones(n)]) * settings.acceleration_limit
    )
    centroids = np.array([o.centroid for o in objects], dtype=float)
    m = len(objects)
    angles = np.arange(POLYGON_SIDES) * 2 * math.pi / POLYGON_SIDES
    rows = np.zeros((m * (POLYGON_SIDES + 1), 3 * m))
    for k, obj in enumerate(objects):
        block = rows[k * (POLYGON_SIDES + 1) : (k + 1) * (POLYGON_SIDES + 1), 3 * k : 3 * k + 3]
        block[:POLYGON_SIDES] = np.column_stack(
            [np.cos(angles), np.sin(angles), -obj.mu_s * math.cos(math.pi / POLYGON_SIDES) * np.ones(POLYGON_SIDES)]
        )
        block[POLYGON_SIDES] = (0.0, 0.0, -1.0)  # a . n >= 0 on the level tray

    def inertial_acceleration(q, qd, qdd):
        kin = inertial_kinematics(robot, q[None], qd[None], qdd[None], centroids, derivatives=False)
        return kin.acceleration[0].ravel()

    friction = toppra.constraint.SecondOrderConstraint(
        inertial_acceleration, lambda q: rows, lambda q: np.zeros(len(rows)), dof=n
    )
    wall, cpu = time.perf_counter(), time.process_time()
    instance = toppra.algorithm.TOPPRA(
        [velocity, acceleration, friction], path, gridpoints=grid, solver_wrapper="seidel"
    )
    trajectory = instance.compute_trajectory(0.0, 0.0)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    result = {"success": trajectory is not None, "wall_s": wall, "cpu_s": cpu}
    if trajectory is None:
        return result
    times = np.append(np.arange(0.0, trajectory.duration, 1.0 / CHECK_RATE), trajectory.duration)
    margins, _ = pinocchio_margins(
        robot, trajectory(times), trajectory(times, 1), trajectory(times, 2), centroids, [o.mu_s for o in objects]
    )
    result.update(
        duration_s=float(trajectory.duration),
        min_margin_500hz=float(margins.min()),
        friction_violations_500hz=int(np.sum(margins < 0.0)),
    )
    return result


def pinocchio_margins(robot: TrayRobot, q, qd, qdd, centroids, mu_s) -> tuple[np.ndarray, np.ndarray]:
    """Exact Coulomb margin mu s - ||t|| and a.n (N, m), m/s^2, from Pinocchio state by state.

    Independent of the planner's own 500 Hz check, which evaluates its samples with the batched
    forward pass of physics.inertial: here every state goes through Pinocchio's forward kinematics
    (inertial_kinematics on chunks below its batching threshold).
    """
    chunks = [
        inertial_kinematics(
            robot,
            q[i : i + CHECK_CHUNK],
            qd[i : i + CHECK_CHUNK],
            qdd[i : i + CHECK_CHUNK],
            centroids,
            derivatives=False,
        )
        for i in range(0, len(q), CHECK_CHUNK)
    ]
    margins, normals = [], []
    for kin in chunks:
        s, tangential_sq, mu, _ = contact_terms(kin, mu_s, FrictionModel.coulomb())
        margins.append(mu * s - np.sqrt(tangential_sq))
        normals.append(s)
    return np.concatenate(margins), np.concatenate(normals)


def level_tray_bound(task: Task) -> float:
    """2 sqrt(d / (mu_min g)) s: bang-bang along the line at the smallest object's mu_s g."""
    return 2.0 * math.sqrt(task.distance / (min(o.mu_s for o in task.objects) * STANDARD_GRAVITY))


# The independent check ----------------------------------------------------------------------
def independent_check(robot: TrayRobot, settings, task: Task, problem, plan) -> dict:
    """What the controller executes (its quintic from the start at rest), checked at 500 Hz.

    Not the planner's verification: the trajectory message's points through the JTC's
    interpolation (`trajectory.sample`), the exact Coulomb margin of every object, the joint
    limits by `check_motion`, and the endpoints against the requested poses.
    """
    executed = plan.trajectory(robot.joint_names).with_start_state(problem.q_start)
    times = np.append(np.arange(0.0, executed.duration, 1.0 / CHECK_RATE), executed.duration)
    q, qd, qdd = sample(executed, times)
    report = {"samples_500hz": int(len(times))}
    if task.objects:
        centroids = np.array([o.centroid for o in task.objects])
        margins, normals = pinocchio_margins(robot, q, qd, qdd, centroids, [o.mu_s for o in task.objects])
        report.update(
            friction_violations=int(np.sum(margins < 0.0)) if task.friction != "none" else None,
            lift_off_violations=int(np.sum(normals <= 0.0)) if task.friction != "none" else None,
            min_margin_m_s2=float(margins.min()),
            min_normal_m_s2=float(normals.min()),
        )
    try:
        validate(executed, robot.joint_names)
        check_motion(
            executed,
            robot.lower,
            robot.upper,
            robot.velocity_limit * settings.velocity_scale,
            np.full(len(robot.joint_names), settings.acceleration_limit * (1.0 + LIMIT_TOLERANCE)),
        )
        report["joint_limits"] = "ok"
    except TrajectoryRejected as error:
        report["joint_limits"] = str(error)
    jerk = np.diff(plan.accelerations, axis=0) / plan.t_step
    report["max_jerk_over_limit"] = float(np.abs(jerk).max() / settings.jerk_limit)
    end_errors = []
    for q_end, position, yaw in ((q[0], task.start, task.start_yaw), (q[-1], task.goal, task.goal_yaw)):
        pose = robot.tray_pose(q_end)
        wanted = level_tray_pose(position, yaw)
        rotation_error = np.linalg.norm(pose[:3, :3] - wanted[:3, :3])
        end_errors.append((float(np.linalg.norm(pose[:3, 3] - position)), float(rotation_error)))
    report["end_position_error_m"] = max(e[0] for e in end_errors)
    report["end_rotation_error"] = max(e[1] for e in end_errors)
    report["end_velocity_max"] = float(np.abs(qd[-1]).max())
    report["violations"] = (
        (report.get("friction_violations") or 0)
        + (report.get("lift_off_violations") or 0)
        + int(report["joint_limits"] != "ok")
        + int(report["max_jerk_over_limit"] > 1.0 + LIMIT_TOLERANCE)
        + int(report["end_position_error_m"] > 1e-6 or report["end_rotation_error"] > 1e-6)
    )
    return report


# Running ----------------------------------------------------------------------------------------
def load_planner_module(spec: str):
    """A planner module by dotted name or by file path (MODULE[:FACTORY]); it provides TransportPlanner."""
    spec = spec.split("@")[0].split(":")[0]
    if spec.endswith(".py"):
        path = Path(spec).resolve()
        module_spec = importlib.util.spec_from_file_location(f"bench_planner_{path.stem}", path)
        module = importlib.util.module_from_spec(module_spec)
        sys.modules[module_spec.name] = module
        module_spec.loader.exec_module(module)
        return module
    return importlib.import_module(spec)


def make_planner(spec: str, robot: TrayRobot):
    """MODULE: MODULE.TransportPlanner(robot, MODULE.PlannerSettings()); MODULE:FACTORY: MODULE.FACTORY(robot).

    MODULE@NAME=VALUE,...: with those PlannerSettings changed (VALUE a Python literal), e.g.
    tray_transport.planning@initial_t_step=0.2501 (the noise floor of the durations).
    """
    spec, _, changes = spec.partition("@")
    module = load_planner_module(spec)
    if ":" in spec:
        return getattr(module, spec.split(":", 1)[1])(robot)
    overrides = {}
    for change in filter(None, changes.split(",")):
        name, _, value = change.partition("=")
        overrides[name] = ast.literal_eval(value)
    return module.TransportPlanner(robot, module.PlannerSettings(**overrides))


def solve(planner, problem) -> tuple[object, float, float]:
    wall, cpu = time.perf_counter(), time.process_time()
    plan = planner.plan(problem)
    return plan, time.perf_counter() - wall, time.process_time() - cpu


def _burn(stop_at: float) -> None:
    """A CPU hog (pure Python) until stop_at (time.time())."""
    x = 0
    while time.time() < stop_at:
        for i in range(100_000):
            x += i * i


def _percentile(values, q) -> float:
    return float(np.percentile(values, q)) if len(values) else math.nan


def summarise(records: list[dict], planners: list[str]) -> dict:
    """Per planner: wall-time figures and ratios to TOPP-RA over the task groups, durations against the baseline."""
    baseline = planners[0]
    summary = {}
    for name in planners:
        groups = {}
        for group, select in (
            ("general_time_optimal", lambda r: r["kind"] in ("general", "near_base") and r["duration_s"] == 0),
            ("paper_time_optimal", lambda r: r["kind"] == "paper" and r["duration_s"] == 0),
            ("fixed_duration", lambda r: r["duration_s"] > 0),
        ):
            chosen = [r for r in records if select(r)]
            if not chosen:
                continue
            walls = [r["planners"][name]["wall_median_s"] for r in chosen]
            cpus = [r["planners"][name]["cpu_median_s"] for r in chosen]
            ratios = [r["planners"][name]["wall_median_s"] / r["toppra_single_cone"]["wall_median_s"] for r in chosen]
            cpu_ratios = [r["planners"][name]["cpu_median_s"] / r["toppra_single_cone"]["cpu_median_s"] for r in chosen]
            all_cone_ratios = [r["planners"][name]["wall_median_s"] / r["toppra"]["wall_median_s"] for r in chosen]
            solves = [s for r in chosen for s in r["planners"][name]["solves"]]
            changes = [
                r["planners"][name]["duration_s"] / r["planners"][baseline]["duration_s"] - 1.0
                for r in chosen
                if r["planners"][name]["success"] and r["planners"][baseline]["success"]
            ]
            groups[group] = {
                "tasks": len(chosen),
                "wall_s": {
                    "median": _percentile(walls, 50),
                    "p90": _percentile(walls, 90),
                    "p95": _percentile(walls, 95),
                    "max": max(walls),
                },
                "cpu_median_s": _percentile(cpus, 50),
                "toppra_single_cone_wall_median_s": _percentile(
                    [r["toppra_single_cone"]["wall_median_s"] for r in chosen], 50
                ),
                "toppra_all_cones_wall_median_s": _percentile([r["toppra"]["wall_median_s"] for r in chosen], 50),
                # The targets' ratio: to TOPP-RA with one friction cone (the issue's measurement).
                "ratio_to_toppra_single_cone": {
                    "median": _percentile(ratios, 50),
                    "p95": _percentile(ratios, 95),
                    "max": max(ratios),
                },
                "cpu_ratio_to_toppra_single_cone_median": _percentile(cpu_ratios, 50),
                "ratio_to_toppra_all_cones": {
                    "median": _percentile(all_cone_ratios, 50),
                    "p95": _percentile(all_cone_ratios, 95),
                    "max": max(all_cone_ratios),
                },
                "p95_over_median_wall": _percentile(walls, 95) / _percentile(walls, 50),
                "qp_solves_median": _percentile([s["qp_solves"] for s in solves], 50),
                "sqp_iterations_median": _percentile([s["sqp_iterations"] for s in solves], 50),
                "search_steps_median": _percentile([s["search_steps"] for s in solves], 50),
                "failures": sum(not s["success"] for s in solves),
                "not_time_optimal": sum(s["success"] and not s["time_optimal"] for s in solves)
                if group != "fixed_duration"
                else None,
                "violations": sum(s["check"]["violations"] for s in solves if s["check"] is not None),
                "duration_over_toppra_median": _percentile(
                    [
                        r["planners"][name]["duration_s"] / r["toppra"]["duration_s"]
                        for r in chosen
                        if r["planners"][name]["success"]
                    ],
                    50,
                ),
                "duration_change_vs_baseline": {
                    "median": _percentile(changes, 50),
                    "max": max(changes) if changes else None,
                    "min": min(changes) if changes else None,
                    "over_0.5_percent": sum(c > 0.005 for c in changes),
                },
                "worst_margin_m_s2": min(
                    (
                        s["check"]["min_margin_m_s2"]
                        for s in solves
                        if s["check"]
                        and "min_margin_m_s2" in s["check"]
                        and s["check"]["friction_violations"] is not None
                    ),
                    default=None,
                ),
            }
        summary[name] = groups
    return summary


def git_head() -> dict:
    def run(*args):
        try:
            done = subprocess.run(["git", "-C", str(REPO), *args], capture_output=True, text=True, timeout=10)
            return done.stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return ""

    return {
        "head": run("rev-parse", "HEAD"),
        "branch": run("rev-parse", "--abbrev-ref", "HEAD"),
        "dirty_files": run("status", "--porcelain").splitlines(),
    }


def machine() -> dict:
    model = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import pinocchio
    import proxsuite

    return {
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "cpu": model,
        "cpu_count": os.cpu_count(),
        "blas_threads": [info.get("num_threads") for info in threadpoolctl.threadpool_info()],
        "numpy": np.__version__,
        "pinocchio": pinocchio.__version__,
        "proxsuite": proxsuite.__version__,
    }


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--planner",
        action="append",
        default=None,
        help="MODULE (dotted name or .py file; its TransportPlanner with its default PlannerSettings) "
        "or MODULE:FACTORY (FACTORY(robot) makes the planner); repeat to compare side by side, "
        "the first is the baseline (default tray_transport.planning)",
    )
    parser.add_argument("--tasks", type=int, default=40, help="general tasks (seeded)")
    parser.add_argument("--seed", type=int, default=18)
    parser.add_argument("--repeats", type=int, default=3, help="solves per task and solver, interleaved")
    parser.add_argument(
        "--fixed-duration-tasks",
        type=int,
        default=8,
        help="general tasks also planned at a fixed duration (plus the paper's cube at mu_s 0.21)",
    )
    parser.add_argument("--quick", action="store_true", help="8 general tasks, 1 repeat, 2 fixed-duration variants")
    parser.add_argument(
        "--background-load",
        type=int,
        default=0,
        help="CPU-bound processes started beside the benchmark for its whole run",
    )
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    if args.quick:
        args.tasks, args.repeats, args.fixed_duration_tasks = 8, 1, 2
    planner_specs = args.planner or ["tray_transport.planning"]
    out = args.out or RESULTS_DIR / ("planner_general_quick.json" if args.quick else "planner_general.json")
    threadpoolctl.threadpool_limits(1, user_api="blas")  # as planner_node

    robot = TrayRobot()
    generation = time.perf_counter()
    tasks, rejected = general_tasks(robot, args.tasks, args.seed)
    tasks += paper_tasks()
    generation = time.perf_counter() - generation
    planners = {spec: make_planner(spec, robot) for spec in planner_specs}
    settings = planners[planner_specs[0]].settings

    hogs = []
    started = time.time()
    load_at_start = [round(x, 2) for x in os.getloadavg()]
    if args.background_load:
        context = multiprocessing.get_context("spawn")
        hogs = [
            context.Process(target=_burn, args=(started + 24 * 3600,), daemon=True) for _ in range(args.background_load)
        ]
        for hog in hogs:
            hog.start()

    records = []
    fixed_wanted = args.fixed_duration_tasks
    try:
        for task in tasks:
            problem = build_problem(task.request(), robot, None, np.array(task.ik_seed), {}, None)
            line = level_line_configurations(robot, task, problem.q_start)
            load_before = os.getloadavg()
            record = _run_task(robot, settings, planners, task, problem, line, args.repeats)
            record["load_average_1min"] = [round(load_before[0], 2), round(os.getloadavg()[0], 2)]
            records.append(record)
            print(_line(record), flush=True)
            fixed = (
                task.kind != "paper"
                and sum(r["duration_s"] > 0 and r["kind"] != "paper" for r in records) < fixed_wanted
            ) or task.name == "paper_cube_mu0.21"
            if fixed and record["toppra"]["success"]:
                duration = round(FIXED_DURATION_FACTOR * record["toppra"]["duration_s"], 3)
                for friction in ("coulomb", "none") if task.kind == "paper" else ("coulomb",):
                    variant = dataclasses.replace(
                        task, name=f"{task.name}_fixed_{friction}", duration=duration, friction=friction
                    )
                    problem = build_problem(variant.request(), robot, None, np.array(variant.ik_seed), {}, None)
                    record = _run_task(robot, settings, planners, variant, problem, line, args.repeats)
                    record["load_average_1min"] = [round(os.getloadavg()[0], 2)] * 2
                    records.append(record)
                    print(_line(record), flush=True)
    finally:
        for hog in hogs:
            hog.terminate()
            hog.join(timeout=5)

    report = {
        "benchmark": "transport planner on general tasks, each beside TOPP-RA on its level line (same run)",
        "command": " ".join([Path(sys.executable).name, *sys.argv]) if argv is None else " ".join(argv),
        "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
        "git": git_head(),
        "machine": machine(),
        "background_load_processes": args.background_load,
        "load_average_1_5_15_min": {"start": load_at_start, "end": [round(x, 2) for x in os.getloadavg()]},
        "planners": planner_specs,
        "baseline": planner_specs[0],
        "task_generation": {
            "seed": args.seed,
            "tasks": args.tasks,
            "rejected_candidates": rejected,
            "seconds": round(generation, 1),
        },
        "settings": {f.name: getattr(settings, f.name) for f in dataclasses.fields(settings)},
        "repeats": args.repeats,
        "summary": summarise(records, planner_specs),
        "targets": {
            "general_median_ratio_to_toppra": 10.0,
            "general_p95_over_median": 3.0,
            "paper_ratio_to_toppra": 3.0,
            "fixed_duration_ratio_to_toppra": 2.0,
            "duration_change_vs_baseline": 0.005,
            "violations": 0,
        },
        "tasks": records,
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=1, default=_json_default) + "\n")
    print(json.dumps(report["summary"], indent=1, default=_json_default))
    return report


def _json_default(value):
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(type(value))


def _run_task(robot, settings, planners: dict, task: Task, problem, line, repeats: int) -> dict:
    """TOPP-RA (every object's cone, and the single cone) and every planner on one task, `repeats` times
    each in rotating order."""
    solvers = [*TOPPRA_VARIANTS, *planners]
    toppra_runs, runs = {name: [] for name in TOPPRA_VARIANTS}, {name: [] for name in planners}
    for repeat in range(repeats):
        order = solvers[repeat % len(solvers) :] + solvers[: repeat % len(solvers)]
        for name in order:
            if name in TOPPRA_VARIANTS:
                objects = task.objects if name == "toppra" else single_cone(task.objects)
                toppra_runs[name].append(toppra_level_line(robot, settings, line, objects))
                continue
            plan, wall, cpu = solve(planners[name], problem)
            check = independent_check(robot, settings, task, problem, plan) if plan.success else None
            runs[name].append(
                {
                    "success": bool(plan.success),
                    "message": plan.message,
                    "time_optimal": bool(plan.time_optimal),
                    "wall_s": wall,
                    "cpu_s": cpu,
                    "planning_time_s": plan.planning_time,
                    "duration_s": plan.duration if plan.success else None,
                    "duration_infeasible_below_s": plan.duration_infeasible_below,
                    "qp_solves": plan.qp_solves,
                    "sqp_iterations": plan.sqp_iterations,
                    "search_steps": plan.search_steps,
                    "check": check,
                }
            )
    record = task.describe()
    record["level_tray_bound_s"] = level_tray_bound(task) if task.objects else None
    for name, solves in toppra_runs.items():
        top = solves[-1]
        record[name] = {
            "success": top["success"],
            "duration_s": top.get("duration_s"),
            "min_margin_500hz": top.get("min_margin_500hz"),
            "friction_violations_500hz": top.get("friction_violations_500hz"),
            "wall_median_s": float(np.median([r["wall_s"] for r in solves])),
            "cpu_median_s": float(np.median([r["cpu_s"] for r in solves])),
            "wall_s": [r["wall_s"] for r in solves],
        }
    top = toppra_runs["toppra"][-1]
    record["planners"] = {}
    for name, solves in runs.items():
        last = solves[-1]
        entry = {
            "success": all(s["success"] for s in solves),
            "duration_s": last["duration_s"],
            "durations_s": [s["duration_s"] for s in solves],
            "wall_median_s": float(np.median([s["wall_s"] for s in solves])),
            "cpu_median_s": float(np.median([s["cpu_s"] for s in solves])),
            "solves": solves,
        }
        if last["duration_s"] is not None:
            if top.get("duration_s"):
                entry["duration_over_toppra"] = last["duration_s"] / top["duration_s"]
            if record["level_tray_bound_s"]:
                entry["duration_over_level_tray_bound"] = last["duration_s"] / record["level_tray_bound_s"]
        record["planners"][name] = entry
    return record


def _line(record: dict) -> str:
    parts = [
        f"{record['name']:<34} d={record['distance_m']:.2f} m yaw={record['yaw_change_deg']:5.1f} "
        f"n={len(record['objects'])} topp={record['toppra']['duration_s'] or float('nan'):.3f} s "
        f"{1e3 * record['toppra']['wall_median_s']:5.1f} ms (1 cone "
        f"{1e3 * record['toppra_single_cone']['wall_median_s']:5.1f} ms) load={record['load_average_1min'][0]:.1f}"
    ]
    for name, entry in record["planners"].items():
        s = entry["solves"][-1]
        parts.append(
            f"  [{name.split('.')[-1]}] {entry['duration_s'] or float('nan'):.4f} s "
            f"{entry['wall_median_s']:.3f} s wall "
            f"({entry['wall_median_s'] / record['toppra_single_cone']['wall_median_s']:.0f}x) "
            f"qp={s['qp_solves']} it={s['sqp_iterations']} steps={s['search_steps']} "
            f"viol={s['check']['violations'] if s['check'] else '-'}"
            f"{'' if s['success'] else ' FAIL ' + s['message'][:60]}"
        )
    return "\n".join(parts)


if __name__ == "__main__":
    main()
