"""Benchmark: every friction-constraint value and Jacobian for H+1 = 33 waypoints and 4 objects.

Target (issue: tray dynamics): median <= 1 ms on one core of the 2-core Debian machine.
Run:  .venv/bin/python bench/bench_friction_constraints.py
Writes bench/results/friction_constraints.json.
"""

from __future__ import annotations

import json
import os
import platform
import sys
import time
from pathlib import Path

for variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(variable, "1")  # one core, before NumPy loads

import numpy as np  # noqa: E402

from tray_transport.model.robot import TrayRobot  # noqa: E402
from tray_transport.physics.friction import FrictionModel, friction_constraints  # noqa: E402
from tray_transport.physics.inertial import inertial_kinematics  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results" / "friction_constraints.json"


def main(repetitions: int = 3000) -> dict:
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    robot = TrayRobot()
    rng = np.random.default_rng(0)
    n_points = 33
    q = rng.uniform(-2.5, 2.5, (n_points, 6))
    qd = rng.uniform(-2, 2, (n_points, 6))
    qdd = rng.uniform(-8, 8, (n_points, 6))
    angles = np.linspace(0, 2 * np.pi, 5)[:-1]
    centroids = np.stack([0.06 * np.cos(angles), 0.06 * np.sin(angles), 0.03 * np.ones(4)], axis=1)
    mu_s = np.array([0.17, 0.18, 0.21, 0.30])
    models = {
        "coulomb": FrictionModel.coulomb(),
        "learned (alpha = 1 - 0.3 v^2)": FrictionModel.learned("quadratic", lambda v: (1 - 0.3 * v**2, -0.6 * v)),
    }
    results = {}
    for label, model in models.items():
        times = []
        for _ in range(repetitions):
            start = time.perf_counter()
            friction_constraints(inertial_kinematics(robot, q, qd, qdd, centroids), mu_s, model)
            times.append(time.perf_counter() - start)
        times_ms = np.array(times[100:]) * 1e3  # the first calls warm caches
        results[label] = {
            "median_ms": round(float(np.median(times_ms)), 4),
            "p95_ms": round(float(np.percentile(times_ms, 95)), 4),
            "min_ms": round(float(times_ms.min()), 4),
        }
    kinematics_only = []
    for _ in range(repetitions):
        start = time.perf_counter()
        inertial_kinematics(robot, q, qd, qdd, centroids)
        kinematics_only.append(time.perf_counter() - start)
    report = {
        "benchmark": "friction constraint values + Jacobians (q, qd, qdd), 33 waypoints x 4 objects",
        "target_median_ms": 1.0,
        "results": results,
        "of_which_pinocchio_kinematics_median_ms": round(float(np.median(kinematics_only[100:]) * 1e3), 4),
        "repetitions": repetitions,
        "machine": {"python": sys.version.split()[0], "platform": platform.platform(), "cores_used": 1},
        "command": "python bench/bench_friction_constraints.py",
        "date": time.strftime("%Y-%m-%d"),
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(report, indent=2))
    return report


if __name__ == "__main__":
    main()
