"""Per planner of a bench_planner_general.py result: how its time-optimal durations compare with the baseline's.

Run:  python research/planning/duration_changes.py RESULT.json
"""

import json
import sys

import numpy as np


def main(path: str) -> None:
    report = json.load(open(path))
    names = report["planners"]
    for name in names[1:]:
        changes, cpu = [], []
        for r in report["tasks"]:
            if r["duration_s"] != 0:
                continue
            base, new = r["planners"][names[0]], r["planners"][name]
            if base["duration_s"] and new["duration_s"]:
                changes.append(100 * (new["duration_s"] / base["duration_s"] - 1))
                cpu.append(new["cpu_median_s"] / base["cpu_median_s"])
        changes = np.array(changes)
        total = (sum(r["planners"][name]["cpu_median_s"] for r in report["tasks"])
                 / sum(r["planners"][names[0]]["cpu_median_s"] for r in report["tasks"]))
        print(f"{name.split(':')[-1]:28s} duration change %: median {np.median(changes):+.2f} "
              f"mean {changes.mean():+.2f} "
              f"min {changes.min():+.2f} max {changes.max():+.2f}; > +0.5 %: {(changes > 0.5).sum()}, "
              f"< -0.5 %: {(changes < -0.5).sum()} of {len(changes)}; CPU / baseline: median {np.median(cpu):.2f}, "
              f"total {total:.2f}")


if __name__ == "__main__":
    main(sys.argv[1])
