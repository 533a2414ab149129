"""Where the planner's time goes on the general benchmark's tasks: CPU time by unit of work, and per search step.

Plans every general task of bench/bench_planner_general.py (same seed) once, BLAS on one thread,
with the planner's units of work wrapped in timers of the process's CPU time (time.process_time,
exclusive: a unit's time less that of the wrapped units inside it), and prints:
- the CPU time by unit: ProxSuite's QP construction, init and solve; the working-set bookkeeping;
  the linearisation (Pinocchio derivatives and friction rows, then the chain rule through the
  state maps); the constraint values of the line search; the 500 Hz verification; the point sets
  and t_step set-up; the rest (the search, Python, numpy elsewhere);
- per search step (FixedStepSQP.run), by how it ended: count, CPU time, SQP iterations, QPs.

Run:  .venv/bin/python bench/bench_planner_profile.py [--tasks 40] [--paper] [--json OUT]
      [--settings NAME=VALUE,...]
"""

from __future__ import annotations

import argparse
import ast
import collections
import json
import os
import sys
import time
import types
from pathlib import Path

for variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(variable, "1")

import numpy as np  # noqa: E402
import proxsuite  # noqa: E402
import threadpoolctl  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_planner_general as bench  # noqa: E402

import tray_transport.planning.constraints as constraints_module  # noqa: E402
import tray_transport.planning.fixed_step_sqp as fixed_step_sqp  # noqa: E402
import tray_transport.planning.time_search as time_search  # noqa: E402
import tray_transport.planning.verification as verification  # noqa: E402
import tray_transport.planning.working_set_qp as working_set_qp  # noqa: E402
from tray_transport.model.robot import TrayRobot  # noqa: E402
from tray_transport.planning import PlannerSettings, TransportPlanner  # noqa: E402
from tray_transport.planning.request import build_problem  # noqa: E402


class ExclusiveTimers:
    """Exclusive CPU time of wrapped callables: each one's time less that of wrapped callables inside it."""

    def __init__(self):
        self.seconds: dict[str, float] = collections.defaultdict(float)
        self.calls: dict[str, int] = collections.defaultdict(int)
        self._children: list[float] = []

    def wrap(self, function, label: str):
        timers = self

        def timed(*args, **kwargs):
            timers._children.append(0.0)
            start = time.process_time()
            try:
                return function(*args, **kwargs)
            finally:
                elapsed = time.process_time() - start
                inner = timers._children.pop()
                timers.seconds[label] += elapsed - inner
                timers.calls[label] += 1
                if timers._children:
                    timers._children[-1] += elapsed

        return timed


UNITS = [
    (constraints_module, "friction_rows", "linearisation: Pinocchio derivatives, friction rows (tray axes)"),
    (constraints_module.StepConstraints, "rows", "linearisation: chain rule through the state maps, bounds"),
    (constraints_module, "friction_values", "constraint values: Pinocchio, tray axes"),
    (constraints_module.StepConstraints, "values", "constraint values: states at the points"),
    (constraints_module.StepConstraints, "set_points", "point set: state maps, linear rows"),
    (constraints_module.StepConstraints, "__init__", "t_step set-up: constraints"),
    (constraints_module.StepConstraints, "meets_joint_rows", "joint-row check"),
    (fixed_step_sqp.FixedStepSQP, "__init__", "t_step set-up: objective"),
    (fixed_step_sqp.FixedStepSQP, "objective", "QP cost (reduced Hessian, gradient)"),
    (fixed_step_sqp.FixedStepSQP, "_merit", "merit"),
    (working_set_qp.WorkingSetQP, "solve", "QP bookkeeping: working set, reduced rows"),
    (verification.Verification, "__call__", "500 Hz verification"),
    (time_search, "joint_limit_bound", "joint-limit bound (Ruckig)"),
]


def instrument(timers: ExclusiveTimers):
    """Wrap the units of work and ProxSuite's dense QP; returns the undo."""
    undo = []
    for owner, name, label in UNITS:
        original = getattr(owner, name)
        setattr(owner, name, timers.wrap(original, label))
        undo.append((owner, name, original))
    real_qp = proxsuite.proxqp.dense.QP

    class TimedQP:
        def __init__(self, *args):
            self._qp = timers.wrap(real_qp, "ProxSuite: QP construction")(*args)
            self.settings, self.results = self._qp.settings, self._qp.results

        def init(self, *args, **kwargs):
            return timers.wrap(self._qp.init, "ProxSuite: init (copy, equilibration)")(*args, **kwargs)

        def solve(self, *args, **kwargs):
            return timers.wrap(self._qp.solve, "ProxSuite: solve")(*args, **kwargs)

    shim = types.SimpleNamespace(
        proxqp=types.SimpleNamespace(
            dense=types.SimpleNamespace(QP=TimedQP),
            InitialGuess=proxsuite.proxqp.InitialGuess,
            QPSolverOutput=proxsuite.proxqp.QPSolverOutput,
        )
    )
    undo.append((working_set_qp, "proxsuite", working_set_qp.proxsuite))
    working_set_qp.proxsuite = shim

    def restore():
        for owner, name, original in reversed(undo):
            setattr(owner, name, original)

    return restore


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", type=int, default=40)
    parser.add_argument("--seed", type=int, default=18)
    parser.add_argument("--paper", action="store_true", help="profile the paper's tasks instead")
    parser.add_argument("--settings", default="", help="PlannerSettings changes, NAME=VALUE,...")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    threadpoolctl.threadpool_limits(1, user_api="blas")
    robot = TrayRobot()
    tasks = bench.paper_tasks() if args.paper else bench.general_tasks(robot, args.tasks, args.seed)[0]
    changes = {}
    for change in filter(None, args.settings.split(",")):
        name, _, value = change.partition("=")
        changes[name] = ast.literal_eval(value)
    planner = TransportPlanner(robot, PlannerSettings(**changes))
    problems = [build_problem(t.request(), robot, None, np.array(t.ik_seed), {}, None) for t in tasks]

    steps = []
    original_run = fixed_step_sqp.FixedStepSQP.run

    def timed_run(self, warm, deadline):
        start = time.process_time()
        step = original_run(self, warm, deadline)
        steps.append(
            {
                "t_step": self.c.t,
                "status": step.status.name,
                "cpu_s": time.process_time() - start,
                "iterations": step.iterations,
                "qp_solves": step.qp_solves,
            }
        )
        return step

    timers = ExclusiveTimers()
    fixed_step_sqp.FixedStepSQP.run = timed_run
    restore = instrument(timers)
    cpu = time.process_time()
    try:
        plans = [planner.plan(problem) for problem in problems]
    finally:
        fixed_step_sqp.FixedStepSQP.run = original_run
        restore()
    cpu = time.process_time() - cpu
    print(f"{len(problems)} plans, {cpu:.2f} s CPU ({cpu / len(problems) * 1e3:.0f} ms a plan), load {os.getloadavg()}")
    categories = dict(timers.seconds)
    categories["rest: the search, Python, numpy elsewhere"] = cpu - sum(categories.values())
    for name, seconds in sorted(categories.items(), key=lambda kv: -kv[1]):
        print(f"  {100 * seconds / cpu:5.1f} %  {seconds:7.3f} s  {timers.calls.get(name, 0):7d} calls  {name}")
    by_status = collections.defaultdict(lambda: [0, 0.0, 0, 0])
    for step in steps:
        entry = by_status[step["status"]]
        entry[0] += 1
        entry[1] += step["cpu_s"]
        entry[2] += step["iterations"]
        entry[3] += step["qp_solves"]
    step_total = sum(s["cpu_s"] for s in steps)
    print(f"search steps: {len(steps)}, {step_total:.2f} s CPU (the rest: polish, bound, set-up)")
    for status, (count, seconds, iterations, qps) in sorted(by_status.items(), key=lambda kv: -kv[1][1]):
        print(
            f"  {count:4d} steps {seconds:7.3f} s ({100 * seconds / cpu:4.1f} %)  {iterations:4d} SQP it "
            f"{qps:4d} QPs  {status}"
        )
    report = {
        "plans": len(problems),
        "cpu_s": cpu,
        "load_average_1_5_15_min": os.getloadavg(),
        "settings_changed": changes,
        "categories_cpu_s": categories,
        "calls": dict(timers.calls),
        "steps": steps,
        "durations_s": [p.duration for p in plans],
    }
    if args.json:
        args.json.write_text(json.dumps(report, indent=1) + "\n")
    return report


if __name__ == "__main__":
    main()
