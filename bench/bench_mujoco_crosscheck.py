"""Benchmark: tray physics vs MuJoCo, object displacement after 0.25 s of constant tray acceleration.

Cases below (0.8), near (1.05) and well above (1.5, 2.0) the slip threshold mu g, for
mu 0.21 and 0.30; mu_k = mu_s on both sides (MuJoCo has one coefficient).
Run:  .venv/bin/python bench/bench_mujoco_crosscheck.py   -> bench/results/mujoco_crosscheck.json
"""

import json
import time
from pathlib import Path

from tray_transport.physics.friction import STANDARD_GRAVITY
from tray_transport.sim.mujoco_check import compare

RESULTS = Path(__file__).resolve().parent / "results" / "mujoco_crosscheck.json"


def main():
    rows = []
    for mu in (0.21, 0.30):
        for factor, comparison in zip(
            (0.8, 1.05, 1.5, 2.0), compare(mu, [f * mu * STANDARD_GRAVITY for f in (0.8, 1.05, 1.5, 2.0)])
        ):
            difference = comparison.tray_physics_mm - comparison.mujoco_mm
            rows.append(
                {
                    "mu": mu,
                    "acceleration_over_mu_g": factor,
                    "tray_physics_mm": round(comparison.tray_physics_mm, 4),
                    "mujoco_mm": round(comparison.mujoco_mm, 4),
                    "difference_mm": round(difference, 4),
                    "relative_difference": round(difference / comparison.mujoco_mm, 4) if factor > 1 else None,
                }
            )
            print(json.dumps(rows[-1]))
    report = {
        "benchmark": "tray physics vs MuJoCo (weld-to-mocap tray, elliptic cones, impratio 10, 0.5 ms)",
        "cases": rows,
        "expectation": "within 10 % above the threshold, < 0.1 mm below it",
        "command": "python bench/bench_mujoco_crosscheck.py",
        "date": time.strftime("%Y-%m-%d"),
    }
    RESULTS.write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
