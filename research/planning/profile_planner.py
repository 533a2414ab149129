"""Where a planner's time goes on the general benchmark tasks: cProfile by category, and per search step.

Runs the time-optimal plan of every general task of bench/bench_planner_general.py (same seed) once
under cProfile, BLAS on one thread, and prints:
- the time by category (the profiler's inclusive time of the functions named in CATEGORIES,
  nested calls counted in the innermost category): ProxSuite QP set-up and solve, working-set
  bookkeeping, linearisation (Pinocchio derivatives, friction Jacobians, row assembly),
  constraint values for the line search, the 500 Hz verification, the t_step set-up, the rest;
- per search step (wrapping _FixedStepSQP.run): how many were feasible / infeasible and the
  time spent in each, by reason.

Run:  PYTHONPATH=. .venv/bin/python research/planning/profile_planner.py [--planner MODULE] [--tasks 40]
      [--json OUT]
"""

from __future__ import annotations

import argparse
import cProfile
import collections
import json
import os
import pstats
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
from tray_transport.robot import TrayRobot  # noqa: E402
from tray_transport.transport_request import build_problem  # noqa: E402

# Category -> (file suffix, function name) pairs whose *own* time (tottime) plus that of their
# non-categorised callees belongs to it. Evaluated from the profile's call graph below.
CATEGORIES = {
    "proxsuite QP init + solve": [("~", "<method 'init'"), ("~", "<method 'solve'")],
    "Pinocchio (derivatives, FK)": [("~", "<built-in method pinocchio")],
    "linearisation (friction Jacobians, row assembly)": [("planner", "_rows"), ("friction", "friction_constraints")],
    "constraint values (line search)": [("planner", "_values")],
    "500 Hz verification": [("planner", "_verify")],
    "QP set-up (working set, reduced rows)": [("planner", "_solve_qp")],
    "t_step set-up (_FixedStepSQP init, points)": [("planner", "__init__"), ("planner", "_set_points")],
    "joint-limit bound (Ruckig)": [("planner", "joint_limit_bound")],
    "polish": [("planner", "polish")],
}


def categorise(stats: pstats.Stats) -> dict[str, float]:
    """Own time of every function, charged to its innermost categorised caller (by call-graph weight)."""
    raw = stats.stats  # func -> (cc, nc, tt, ct, callers)

    def category_of(func):
        filename, _, name = func
        for category, patterns in CATEGORIES.items():
            for file_part, name_part in patterns:
                if file_part == "~":
                    if filename == "~" and name.startswith(name_part):
                        return category
                elif file_part in Path(filename).stem and name == name_part:
                    return category
        return None

    # Inclusive-time shares: walk up the callers, splitting each function's own time by the
    # cumulative time each caller attributes to it.
    memo: dict = {}

    def shares(func, depth=0):
        if func in memo:
            return memo[func]
        own = category_of(func)
        if own is not None:
            memo[func] = {own: 1.0}
            return memo[func]
        callers = raw[func][4]
        if not callers or depth > 60:
            memo[func] = {"other (Python, numpy outside the above)": 1.0}
            return memo[func]
        memo[func] = {"other (Python, numpy outside the above)": 1.0}  # breaks cycles
        total = sum(c[3] for c in callers.values()) or 1.0
        result: dict[str, float] = collections.defaultdict(float)
        for caller, caller_stats in callers.items():
            weight = caller_stats[3] / total
            for category, share in shares(caller, depth + 1).items():
                result[category] += weight * share
        memo[func] = dict(result)
        return memo[func]

    totals: dict[str, float] = collections.defaultdict(float)
    for func, (_, _, tottime, _, _) in raw.items():
        for category, share in shares(func).items():
            totals[category] += tottime * share
    return dict(totals)


class ExclusiveTimers:
    """Exclusive wall time of wrapped callables: each one's time minus that of wrapped callables inside it."""

    def __init__(self):
        self.seconds: dict[str, float] = collections.defaultdict(float)
        self.calls: dict[str, int] = collections.defaultdict(int)
        self._children: list[float] = []

    def wrap(self, function, label: str):
        timers = self

        def timed(*args, **kwargs):
            timers._children.append(0.0)
            start = time.perf_counter()
            try:
                return function(*args, **kwargs)
            finally:
                elapsed = time.perf_counter() - start
                inner = timers._children.pop()
                timers.seconds[label] += elapsed - inner
                timers.calls[label] += 1
                if timers._children:
                    timers._children[-1] += elapsed

        return timed


def instrument(module, timers: ExclusiveTimers, time_pinocchio: bool = True):
    """Wrap the planner's methods, ProxSuite's QP and the friction module's Pinocchio calls; returns undo."""
    import types

    import proxsuite as real_proxsuite

    import tray_transport.friction as friction_module

    undo = []

    def patch(owner, name, label):
        original = getattr(owner, name)
        setattr(owner, name, timers.wrap(original, label))
        undo.append((owner, name, original))

    sqp = module._FixedStepSQP
    for name, label in (("_rows", "linearisation: rows, Jacobian chain rule"),
                        ("_values", "constraint values (line search, warm start)"),
                        ("_solve_qp", "QP set-up: working set, reduced rows, bookkeeping"),
                        ("__init__", "t_step set-up"), ("_set_points", "t_step set-up: points, linear rows"),
                        ("_meets_joint_rows", "joint-row check"), ("_merit", "merit")):
        if hasattr(sqp, name):
            patch(sqp, name, label)
    patch(module.TransportPlanner, "_verify", "500 Hz verification (sampling, margins)")
    patch(module.TransportPlanner, "joint_limit_bound", "joint-limit bound (Ruckig)")
    patch(friction_module, "friction_constraints", "linearisation: friction Jacobians")
    patch(friction_module, "_batched_values", "batched kinematics (values, numpy)")

    real_qp = real_proxsuite.proxqp.dense.QP

    class TimedQP:
        def __init__(self, *args):
            self._qp = timers.wrap(real_qp, "ProxSuite: QP construction")(*args)
            self.settings, self.results = self._qp.settings, self._qp.results

        def init(self, *args, **kwargs):
            return timers.wrap(self._qp.init, "ProxSuite: init (copy, equilibration)")(*args, **kwargs)

        def solve(self, *args, **kwargs):
            return timers.wrap(self._qp.solve, "ProxSuite: solve")(*args, **kwargs)

    shim = types.SimpleNamespace(proxqp=types.SimpleNamespace(
        dense=types.SimpleNamespace(QP=TimedQP), InitialGuess=real_proxsuite.proxqp.InitialGuess,
        QPSolverOutput=real_proxsuite.proxqp.QPSolverOutput))
    if hasattr(module, "proxsuite"):
        undo.append((module, "proxsuite", module.proxsuite))
        module.proxsuite = shim
    for qp_module_name in getattr(module, "QP_MODULES", ()):
        qp_module = sys.modules[qp_module_name]
        undo.append((qp_module, "proxsuite", qp_module.proxsuite))
        qp_module.proxsuite = shim

    real_pin = friction_module.pin

    class TimedPin:
        def __getattr__(self, name):
            value = getattr(real_pin, name)
            if callable(value) and not isinstance(value, type):
                return timers.wrap(value, "Pinocchio: kinematics and derivatives")
            return value

    if time_pinocchio:  # a million wrapped calls: adds its own overhead to the categories above them
        undo.append((friction_module, "pin", real_pin))
        friction_module.pin = TimedPin()

    def restore():
        for owner, name, original in reversed(undo):
            setattr(owner, name, original)

    return restore


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--planner", default="tray_transport.planner")
    parser.add_argument("--tasks", type=int, default=40)
    parser.add_argument("--seed", type=int, default=18)
    parser.add_argument("--paper", action="store_true", help="profile the paper's tasks instead")
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--top", type=int, default=25)
    parser.add_argument("--time-pinocchio", action="store_true",
                        help="also time friction.py's Pinocchio calls (adds wrapper overhead)")
    parser.add_argument("--cprofile", action="store_true", help="cProfile categories instead of the timers")
    args = parser.parse_args(argv)
    threadpoolctl.threadpool_limits(1, user_api="blas")
    robot = TrayRobot()
    if args.paper:
        tasks = bench.paper_tasks()
    else:
        tasks, _ = bench.general_tasks(robot, args.tasks, args.seed)
    module = bench.load_planner_module(args.planner)
    planner = bench.make_planner(args.planner, robot)
    problems = [build_problem(t.request(), robot, None, np.array(t.ik_seed), {}, None) for t in tasks]

    steps = []
    original_run = module._FixedStepSQP.run

    def timed_run(self, warm, deadline):
        start = time.perf_counter()
        outcome = original_run(self, warm, deadline)
        reason = outcome.reason.split(" of ")[0].split(" at ")[0].split(" need")[0]
        steps.append({"t": self.t, "feasible": outcome.feasible, "reason": reason,
                      "seconds": time.perf_counter() - start, "iterations": outcome.iterations,
                      "qp_solves": outcome.qp_solves})
        return outcome

    module._FixedStepSQP.run = timed_run
    timers = ExclusiveTimers()
    restore = instrument(module, timers, args.time_pinocchio) if not args.cprofile else (lambda: None)
    profiler = cProfile.Profile()
    wall = time.perf_counter()
    plans = []
    try:
        if args.cprofile:
            profiler.enable()
        for problem in problems:
            plans.append(planner.plan(problem))
        profiler.disable()
    finally:
        module._FixedStepSQP.run = original_run
        restore()
    wall = time.perf_counter() - wall
    print(f"{len(problems)} plans, {wall:.2f} s, load {os.getloadavg()[0]:.2f}")
    if args.cprofile:
        stats = pstats.Stats(profiler)
        categories = categorise(stats)
    else:
        categories = dict(timers.seconds)
        categories["rest (search loop, Python, numpy elsewhere)"] = wall - sum(categories.values())
    total = sum(categories.values())
    for name, seconds in sorted(categories.items(), key=lambda kv: -kv[1]):
        calls = timers.calls.get(name, 0)
        print(f"  {100 * seconds / total:5.1f} %  {seconds:7.3f} s  {calls:7d} calls  {name}")
    by_reason = collections.defaultdict(lambda: [0, 0.0, 0, 0])
    for step in steps:
        entry = by_reason[("feasible" if step["feasible"] else "infeasible") + ": " + step["reason"]]
        entry[0] += 1
        entry[1] += step["seconds"]
        entry[2] += step["iterations"]
        entry[3] += step["qp_solves"]
    step_total = sum(s["seconds"] for s in steps)
    print(f"search steps: {len(steps)}, {step_total:.2f} s (rest of the plans: polish, set-up)")
    for reason, (count, seconds, iterations, qps) in sorted(by_reason.items(), key=lambda kv: -kv[1][1]):
        print(f"  {count:4d} steps {seconds:7.3f} s ({100 * seconds / wall:4.1f} %)  {iterations:4d} SQP it "
              f"{qps:4d} QPs  {reason}")
    if args.cprofile:
        stats.sort_stats("tottime").print_stats(args.top)
    report = {
        "planner": args.planner,
        "plans": len(problems),
        "wall_s": wall,
        "load_average_1min": os.getloadavg()[0],
        "categories_s": categories,
        "calls": dict(timers.calls),
        "steps": steps,
        "durations_s": [p.duration for p in plans],
    }
    if args.json:
        args.json.write_text(json.dumps(report, indent=1) + "\n")
    return report


if __name__ == "__main__":
    main()
