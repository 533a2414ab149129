"""Benchmark: the transport planner on the paper's task, beside TOPP-RA and a closed-form bound.

Paper's task: tray from (0.75, 0.30, 0.20) to (0.15, 0.80, 0.20) m in `base`, level at both
ends; one cube at the tray centre, or four objects evenly around it; mu_s in {0.17, 0.21, 0.30}.

For each case: planning latency (median, p95 over the runs), trajectory duration, and
friction-margin / lift-off violations of the trajectory as the joint trajectory controller
executes it (its quintic through our points, sampled at 500 Hz).

Beside it, in the same run:
- TOPP-RA along a straight Cartesian line with the tray kept level (IK at 201 grid points),
  the same joint velocity and acceleration limits, no jerk limit, and the friction cone as an
  inscribed 16-gon (mu cos(pi/16) = 0.981 mu); its 500 Hz samples are checked on the exact cone.
- The closed-form level-tray bound 2 sqrt(d / (mu_s g)): bang-bang at mu_s g along the line.

Planning time is wall-clock (median, p95) and, beside it, the process's CPU time (median),
which stays meaningful when other jobs share the machine; the load average is recorded.

Run:  .venv/bin/python bench/bench_planner.py [--runs 20]
Writes bench/results/planner.json.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

for variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(variable, "1")

import numpy as np  # noqa: E402
import toppra  # noqa: E402
import toppra.algorithm  # noqa: E402
import toppra.constraint  # noqa: E402

from tray_transport.model.objects import TransportedObject  # noqa: E402
from tray_transport.model.robot import TrayRobot, level_tray_pose  # noqa: E402
from tray_transport.model.trajectory import sample  # noqa: E402
from tray_transport.physics.friction import STANDARD_GRAVITY, FrictionModel, friction_margin  # noqa: E402
from tray_transport.physics.inertial import inertial_kinematics  # noqa: E402
from tray_transport.planning import PlannerSettings, TransportPlanner, TransportProblem  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results" / "planner.json"
START, GOAL = np.array([0.75, 0.30, 0.20]), np.array([0.15, 0.80, 0.20])
POLYGON_SIDES = 16


def objects_for(mu_s: float, count: int) -> list[TransportedObject]:
    if count == 1:
        return [TransportedObject("cube", (0.0, 0.0, 0.025), mu_s)]
    angles = np.arange(count) * 2 * math.pi / count
    return [
        TransportedObject(f"object{i}", (0.08 * math.cos(a), 0.08 * math.sin(a), 0.025), mu_s)
        for i, a in enumerate(angles)
    ]


def executed_violations(robot, plan, q_start, objects) -> dict:
    trajectory = plan.trajectory(robot.joint_names).with_start_state(q_start)
    times = np.append(np.arange(0.0, trajectory.duration, 0.002), trajectory.duration)
    q, qd, qdd = sample(trajectory, times)
    centroids = np.array([o.centroid for o in objects])
    margins, normals = friction_margin(robot, q, qd, qdd, centroids, [o.mu_s for o in objects], FrictionModel.coulomb())
    tilt = np.degrees(np.arccos(np.clip([robot.tray_normal(x)[2] for x in q], -1.0, 1.0)))
    return {
        "samples_500hz": int(len(times)),
        "friction_violations": int(np.sum(margins < 0.0)),
        "lift_off_violations": int(np.sum(normals <= 0.0)),
        "min_margin_m_s2": round(float(margins.min()), 5),
        "max_tilt_deg": round(float(tilt.max()), 2),
        "velocity_limit_violations": int(np.sum(np.abs(qd) > robot.velocity_limit + 1e-9)),
    }


def toppra_level_line(robot: TrayRobot, settings: PlannerSettings, q_start, mu_s: float, centroid) -> dict:
    """TOPP-RA on the straight level-tray line with the friction cone as an inscribed polygon."""
    grid = np.linspace(0.0, 1.0, 201)
    waypoints, seed = [], q_start
    for s in grid:
        seed = robot.ik_tray_nearest(level_tray_pose(START + s * (GOAL - START)), seed=seed)
        waypoints.append(seed)
    path = toppra.SplineInterpolator(grid, np.array(waypoints))
    n = len(robot.joint_names)
    velocity = toppra.constraint.JointVelocityConstraint(
        np.column_stack([-robot.velocity_limit, robot.velocity_limit]) * settings.velocity_scale
    )
    acceleration = toppra.constraint.JointAccelerationConstraint(
        np.column_stack([-np.ones(n), np.ones(n)]) * settings.acceleration_limit
    )
    centroid = np.asarray(centroid, dtype=float)[None, :]

    def inertial_acceleration(q, qd, qdd):
        kin = inertial_kinematics(robot, q[None], qd[None], qdd[None], centroid, derivatives=False)
        return kin.acceleration[0, 0]

    angles = np.arange(POLYGON_SIDES) * 2 * math.pi / POLYGON_SIDES
    rows = np.column_stack(
        [np.cos(angles), np.sin(angles), -mu_s * math.cos(math.pi / POLYGON_SIDES) * np.ones(POLYGON_SIDES)]
    )
    friction = toppra.constraint.SecondOrderConstraint(
        inertial_acceleration, lambda q: rows, lambda q: np.zeros(POLYGON_SIDES), dof=n
    )
    start = time.perf_counter()
    instance = toppra.algorithm.TOPPRA([velocity, acceleration, friction], path, gridpoints=grid)
    trajectory = instance.compute_trajectory(0.0, 0.0)
    solve_time = time.perf_counter() - start
    if trajectory is None:
        return {"success": False}
    times = np.append(np.arange(0.0, trajectory.duration, 0.002), trajectory.duration)
    q, qd, qdd = trajectory(times), trajectory(times, 1), trajectory(times, 2)
    margins, _ = friction_margin(robot, q, qd, qdd, centroid, [mu_s], FrictionModel.coulomb())
    return {
        "success": True,
        "duration_s": round(float(trajectory.duration), 4),
        "solve_time_ms": round(solve_time * 1e3, 1),
        "friction_violations_500hz": int(np.sum(margins < 0.0)),
        "samples_500hz": int(len(times)),
        "min_margin_m_s2": round(float(margins.min()), 4),
    }


def main() -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=20)
    args = parser.parse_args()
    robot = TrayRobot()
    settings = PlannerSettings()
    planner = TransportPlanner(robot, settings)
    q_start = robot.ik_tray_nearest(level_tray_pose(START), seed=[0.55, -2.75, -1.07, -0.88, -1.57, -2.1])
    q_goal = robot.ik_tray_nearest(level_tray_pose(GOAL), seed=q_start)
    distance = float(np.linalg.norm(GOAL - START))
    cases = []
    unconstrained = planner.plan(TransportProblem(q_start, q_goal, objects_for(0.21, 1), None))
    for mu_s in (0.17, 0.21, 0.30):
        for count in (1, 4):
            objects = objects_for(mu_s, count)
            latencies, cpu_times, plans = [], [], []
            for _ in range(args.runs):
                cpu_start = time.process_time()
                plan = planner.plan(TransportProblem(q_start, q_goal, objects, FrictionModel.coulomb()))
                cpu_times.append(time.process_time() - cpu_start)
                latencies.append(plan.planning_time)
                plans.append(plan)
            plan = plans[-1]
            case = {
                "mu_s": mu_s,
                "objects": count,
                "success_rate": sum(p.success for p in plans) / len(plans),
                "duration_s": round(plan.duration, 4),
                "planning_median_ms": round(1e3 * float(np.median(latencies)), 1),
                "planning_p95_ms": round(1e3 * float(np.percentile(latencies, 95)), 1),
                # CPU time of this process: what the plan costs when other jobs share the cores.
                "planning_cpu_median_ms": round(1e3 * float(np.median(cpu_times)), 1),
                "sqp_iterations": plan.sqp_iterations,
                "qp_solves": plan.qp_solves,
                "search_steps": plan.search_steps,
                "executed_check": executed_violations(robot, plan, q_start, objects),
                "level_tray_bound_s": round(2.0 * math.sqrt(distance / (mu_s * STANDARD_GRAVITY)), 4),
            }
            if count == 1:
                case["toppra_level_line"] = toppra_level_line(robot, settings, q_start, mu_s, objects[0].centroid)
            cases.append(case)
            print(json.dumps(case), flush=True)
    report = {
        "benchmark": "transport planner on the paper's task (Coulomb), with TOPP-RA and the level-tray bound",
        "settings": {
            "horizon": settings.horizon,
            "velocity_limit_rad_s": float(robot.velocity_limit[0]),
            "acceleration_limit_rad_s2": settings.acceleration_limit,
            "jerk_limit_rad_s3": settings.jerk_limit,
            "interior_points": settings.interior_points,
        },
        "unconstrained": {
            "duration_s": round(unconstrained.duration, 4),
            "planning_ms": round(1e3 * unconstrained.planning_time, 1),
            "coulomb_min_margin_m_s2": round(unconstrained.min_friction_margin, 3),
        },
        "cases": cases,
        "paper": {"coulomb_cube_duration_s": 1.124, "coulomb_range_s": [1.058, 1.226]},
        "targets": {"planning_median_ms": 250, "violations_500hz": 0},
        "runs_per_case": args.runs,
        "machine": {
            "python": sys.version.split()[0],
            "platform": platform.platform(),
            "load_average_1_5_15_min_at_end": [round(x, 2) for x in os.getloadavg()],
        },
        "command": f"python bench/bench_planner.py --runs {args.runs}",
        "date": time.strftime("%Y-%m-%d"),
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(report, indent=2) + "\n")
    return report


if __name__ == "__main__":
    main()
