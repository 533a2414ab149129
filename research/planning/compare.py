"""Side-by-side table of a bench_planner_general.py result: per task and planner, duration, CPU, QPs, steps.

Run:  python research/planning/compare.py bench/results/planner_general.json [--tasks]
"""

from __future__ import annotations

import json
import sys


def _cell(record: dict, name: str, base: str) -> str:
    entry = record["planners"][name]
    solve = entry["solves"][-1]
    duration, reference = entry["duration_s"], record["planners"][base]["duration_s"]
    change = (duration / reference - 1) * 100 if duration and reference else float("nan")
    flag = "" if solve["check"] is None or solve["check"]["violations"] == 0 else " VIOL"
    return (f"{duration or float('nan'):.4f} {change:+5.2f}% {1e3 * entry['cpu_median_s']:6.0f}ms "
            f"q{solve['qp_solves']:3d} s{solve['search_steps']:2d}{flag}")


def main(path: str, per_task: bool) -> None:
    report = json.load(open(path))
    names = report["planners"]
    base = names[0]
    short = [n.split(".")[-1] for n in names]
    if per_task:
        print(f"{'task':34s} {'topp ms':>7s} " + " ".join(f"{s[:22]:>40s}" for s in short))
        for r in report["tasks"]:
            cells = " ".join(f"{_cell(r, n, base):>40s}" for n in names)
            print(f"{r['name']:34s} {1e3 * r['toppra']['cpu_median_s']:7.1f} {cells}")
    print("load", report["load_average_1_5_15_min"], "repeats", report["repeats"])
    for group in ("general_time_optimal", "paper_time_optimal", "fixed_duration"):
        print(group)
        for n, s in zip(names, short):
            g = report["summary"][n].get(group)
            if not g:
                continue
            change = g["duration_change_vs_baseline"]
            print(f"  {s[:28]:28s} wall med {g['wall_s']['median']:.3f} p95 {g['wall_s']['p95']:.3f} "
                  f"max {g['wall_s']['max']:.3f} cpu med {g['cpu_median_s']:.3f} | "
                  f"ratio med {g['ratio_to_toppra']['median']:5.1f} p95 {g['ratio_to_toppra']['p95']:5.1f} "
                  f"cpu-ratio {g['cpu_ratio_to_toppra_median']:5.1f} p95/med {g['p95_over_median_wall']:.2f} | "
                  f"QPs {g['qp_solves_median']:.0f} steps {g['search_steps_median']:.0f} | "
                  f"dur vs base max {100 * (change['max'] or 0):+.2f}% min {100 * (change['min'] or 0):+.2f}% "
                  f">0.5%: {change['over_0.5_percent']} | viol {g['violations']} fail {g['failures']} "
                  f"notopt {g['not_time_optimal']}")


if __name__ == "__main__":
    main(sys.argv[1], "--tasks" in sys.argv)
