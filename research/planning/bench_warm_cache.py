"""Warm starts across requests: a planner with a SolutionCache on similar transports, beside one without.

Sequences (seeded): for each general task of bench_planner_general.py, the task and then a neighbour
(goal 3 cm away in a random horizontal direction, yaw 5 deg more, same objects), then the task again;
and the paper's task through its objects as the demo runs them (cube mu_s 0.21, 4 objects 0.17, cube 0.30,
cube 0.17, 4 objects 0.21). Each request is planned by the cached planner in sequence and, interleaved,
by the same planner without a cache. Recorded: CPU time, QPs, search steps, duration, and violations
by the benchmark's independent 500 Hz check.

Run:  PYTHONPATH=. .venv/bin/python research/planning/bench_warm_cache.py [--tasks 20] [--out FILE]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time
from pathlib import Path

for variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(variable, "1")

import numpy as np  # noqa: E402
import threadpoolctl  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "bench"))

import bench_planner_general as bench  # noqa: E402
from research.planning import planner_fast  # noqa: E402
from tray_transport.friction import TransportedObject  # noqa: E402
from tray_transport.robot import TrayRobot  # noqa: E402
from tray_transport.transport_request import RequestError, build_problem  # noqa: E402


def neighbour(task: bench.Task, rng) -> bench.Task:
    heading = rng.uniform(-math.pi, math.pi)
    goal = task.goal + 0.03 * np.array([math.cos(heading), math.sin(heading), 0.0])
    return dataclasses.replace(task, name=task.name + "_neighbour", goal=goal, goal_yaw=task.goal_yaw + math.radians(5))


def paper_sequence() -> list[bench.Task]:
    base = bench.paper_tasks()[1]
    ring = [TransportedObject(f"object{i}", (0.08 * math.cos(a), 0.08 * math.sin(a), 0.025), 0.0)
            for i, a in enumerate(np.arange(4) * math.pi / 2)]
    sequence = []
    for name, objects in (("cube0.21", [TransportedObject("cube", (0, 0, 0.025), 0.21)]),
                          ("ring0.17", [dataclasses.replace(o, mu_s=0.17) for o in ring]),
                          ("cube0.30", [TransportedObject("cube", (0, 0, 0.025), 0.30)]),
                          ("cube0.17", [TransportedObject("cube", (0, 0, 0.025), 0.17)]),
                          ("ring0.21", [dataclasses.replace(o, mu_s=0.21) for o in ring])):
        sequence.append(dataclasses.replace(base, name="paper_" + name, objects=objects))
    return sequence


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", type=int, default=20)
    parser.add_argument("--seed", type=int, default=18)
    parser.add_argument("--variant", default="engineering", help="planner_fast factory without a cache")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    threadpoolctl.threadpool_limits(1, user_api="blas")
    robot = TrayRobot()
    rng = np.random.default_rng(args.seed + 1)
    tasks, _ = bench.general_tasks(robot, args.tasks, args.seed)
    sequence = []
    for task in tasks:
        sequence += [task, neighbour(task, rng), dataclasses.replace(task, name=task.name + "_again")]
    sequence += paper_sequence()
    cold = getattr(planner_fast, args.variant)(robot)
    warm = getattr(planner_fast, args.variant)(robot)
    warm.cache = planner_fast.SolutionCache()
    settings = cold.settings
    rows = []
    for task in sequence:
        try:
            problem = build_problem(task.request(), robot, None, np.array(task.ik_seed), {}, None)
        except RequestError as error:
            print(task.name, "refused:", error)
            continue
        row = {"name": task.name}
        for label, planner in (("cold", cold), ("cached", warm)):
            cpu = time.process_time()
            plan = planner.plan(problem)
            cpu = time.process_time() - cpu
            check = bench.independent_check(robot, settings, task, problem, plan) if plan.success else None
            row[label] = {"cpu_s": cpu, "duration_s": plan.duration if plan.success else None,
                          "qp_solves": plan.qp_solves, "search_steps": plan.search_steps,
                          "time_optimal": plan.time_optimal, "violations": check["violations"] if check else None}
        rows.append(row)
        c, w = row["cold"], row["cached"]
        print(f"{task.name:28s} cold {c['duration_s']:.4f} s {1e3 * c['cpu_s']:5.0f} ms q{c['qp_solves']:3d} "
              f"s{c['search_steps']:2d} | cached {w['duration_s']:.4f} s "
              f"({100 * (w['duration_s'] / c['duration_s'] - 1):+.2f} %) {1e3 * w['cpu_s']:5.0f} ms "
              f"q{w['qp_solves']:3d} s{w['search_steps']:2d} viol {w['violations']}", flush=True)
    summary = {}
    for kind in ("", "_neighbour", "_again", "paper_"):
        chosen = [r for r in rows if (r["name"].startswith("paper_") if kind == "paper_" else
                                      (not r["name"].startswith("paper_") and
                                       (r["name"].endswith(kind) if kind else r["name"][-2:].isdigit())))]
        if not chosen:
            continue
        changes = [100 * (r["cached"]["duration_s"] / r["cold"]["duration_s"] - 1) for r in chosen]
        summary[kind or "first"] = {
            "requests": len(chosen),
            "cpu_median_cold_s": float(np.median([r["cold"]["cpu_s"] for r in chosen])),
            "cpu_median_cached_s": float(np.median([r["cached"]["cpu_s"] for r in chosen])),
            "cpu_total_ratio": sum(r["cached"]["cpu_s"] for r in chosen) / sum(r["cold"]["cpu_s"] for r in chosen),
            "duration_change_percent": {"median": float(np.median(changes)), "min": min(changes), "max": max(changes),
                                        "over_0.5": int(sum(c > 0.5 for c in changes))},
            "violations": sum(r["cached"]["violations"] or 0 for r in chosen),
            "not_time_optimal": sum(not r["cached"]["time_optimal"] for r in chosen),
        }
    report = {"command": " ".join(sys.argv), "date": time.strftime("%Y-%m-%d %H:%M:%S"), "variant": args.variant,
              "load_average_end": os.getloadavg(), "summary": summary, "requests": rows}
    print(json.dumps(summary, indent=1))
    if args.out:
        args.out.write_text(json.dumps(report, indent=1) + "\n")
    return report


if __name__ == "__main__":
    main()
