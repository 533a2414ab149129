"""Benchmark: alpha fitted on samples of hidden laws, inside the trained speeds and beyond them.

Issue #17's measurement: samples (v, alpha_true(v) + noise) of several hidden laws (falling
1 - c v^p for several c, p, and a flat one), 20-85 of them over the demo's collection speeds
(PLA 0.20-0.31 m/s, glass 0.13-0.46 m/s, and the arcs' 0.13-1.2 m/s), without and with noise
and outliers (false alarms: alpha uniform in [0.2, 1.0]). Every method is scored inside the
trained range and beyond it up to 1.6 m/s (the transports' tray speeds): RMSE, and the largest
excess over the truth (> 0: claims more friction than there is, where the planner uses it).

Methods: the paper's MLP as exported (learning.alpha_model, linear beyond its data), the safe
alpha (learning.safe_alpha) with each extrapolation (a speed limit at the trained range +
speed_margin, or a falling power-law lower confidence bound), and the MLP as the safe alpha's
central fit.

Run:  .venv/bin/python bench/bench_safe_alpha.py [--seeds 2] [--no-mlp]
Writes bench/results/safe_alpha.json (with the command, the machine and its load average).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from tray_transport.learning.safe_alpha import POWER, SPEED_LIMIT, SafeAlphaSettings, fit_safe_alpha

RESULTS = Path(__file__).resolve().parent / "results"
LAWS = {
    "1-0.35v^1.5 (sim)": (0.35, 1.5),
    "1-0.2v^2": (0.2, 2.0),
    "1-0.5v": (0.5, 1.0),
    "1-0.15v^3": (0.15, 3.0),
    "flat 1": (0.0, 1.0),
}
RANGES = {"PLA 0.20-0.31": (0.20, 0.31), "glass 0.13-0.46": (0.13, 0.46), "arcs 0.13-1.2": (0.13, 1.2)}
SCENARIOS = {  # samples, noise sd (alpha), outlier fraction
    "20, clean": (20, 0.0, 0.0),
    "40, noise 0.01": (40, 0.01, 0.0),
    "85, noise 0.02, 10% outliers": (85, 0.02, 0.1),
}
BEYOND = 1.6  # m/s


def law(c: float, p: float):
    return lambda v: np.clip(1.0 - c * np.asarray(v, float) ** p, 0.0, 1.0)


def samples(truth, speed_range, n, noise, outliers, rng) -> tuple[np.ndarray, np.ndarray]:
    v = rng.uniform(*speed_range, n)
    a = truth(v) + rng.normal(0.0, noise, n) if noise > 0 else truth(v)
    a = np.where(rng.random(n) < outliers, rng.uniform(0.2, 1.0, n), a)
    return v, np.clip(a, 0.05, 1.2)


def score(model, truth, speed_range) -> dict:
    """RMSE and largest excess over the truth inside the range and beyond it (to BEYOND m/s); and where
    the model falls to 0.2 (m/s: how fast the planner may take the tray under it)."""
    inside = np.linspace(*speed_range, 200)
    beyond = np.linspace(speed_range[1], BEYOND, 300)[1:]
    out = {}
    for name, grid in (("in", inside), ("beyond", beyond)):
        if not len(grid):
            continue
        error = model(grid)[0] - truth(grid)
        out[f"rmse_{name}"] = float(np.sqrt(np.mean(error**2)))
        out[f"max_excess_{name}"] = float(error.max())
    fine = np.linspace(0.0, 3.0, 3001)
    low = fine[model(fine)[0] < 0.2]
    out["speed_at_alpha_0.2"] = float(low[0]) if len(low) else None
    return out


def summarise(rows: list[dict]) -> dict:
    summary = {}
    methods = dict.fromkeys(m for r in rows for m, v in r.items() if isinstance(v, dict))
    for method in methods:
        for range_name in RANGES:
            cells = [r[method] for r in rows if method in r and r["range"] == range_name]
            if not cells:
                continue
            beyond = [x for x in cells if "rmse_beyond" in x]
            summary.setdefault(method, {})[range_name] = {
                "cases": len(cells),
                "rmse_in_range": [min(x["rmse_in"] for x in cells), max(x["rmse_in"] for x in cells)],
                "max_excess_in_range": max(x["max_excess_in"] for x in cells),
                "rmse_beyond_range": [min(x["rmse_beyond"] for x in beyond), max(x["rmse_beyond"] for x in beyond)],
                "max_excess_beyond_range": max(x["max_excess_beyond"] for x in beyond),
                "cases_above_truth_beyond_by_0.03": sum(x["max_excess_beyond"] > 0.03 for x in beyond),
            }
    return summary


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--no-mlp", action="store_true", help="leave out the paper's MLP (torch, slow)")
    parser.add_argument("--out", type=Path, default=RESULTS / "safe_alpha.json")
    args = parser.parse_args(argv)
    started, load = time.perf_counter(), [round(x, 2) for x in os.getloadavg()]
    methods = {
        "safe, speed limit (margin 0.1 m/s)": SafeAlphaSettings(extrapolation=SPEED_LIMIT),
        "safe, power LCB": SafeAlphaSettings(extrapolation=POWER),
    }
    if not args.no_mlp:
        import torch

        torch.set_num_threads(1)
        from tray_transport.learning.alpha_model import train_alpha
    rows = []
    for law_name, (c, p) in LAWS.items():
        truth = law(c, p)
        for range_name, speed_range in RANGES.items():
            for scenario, (n, noise, outliers) in SCENARIOS.items():
                for seed in range(args.seeds):
                    v, a = samples(truth, speed_range, n, noise, outliers, np.random.default_rng(seed))
                    evidence = np.column_stack([v, a])
                    row: dict = {"law": law_name, "range": range_name, "scenario": scenario, "seed": seed}
                    for method, settings in methods.items():
                        row[method] = score(fit_safe_alpha(evidence, settings=settings), truth, speed_range)
                    if not args.no_mlp and seed == 0:
                        fit_start = time.perf_counter()
                        mlp = train_alpha(v, a, "hidden", "x", 0.2, seed=seed).exported()
                        row["paper MLP (as exported)"] = score(mlp, truth, speed_range) | {
                            "fit_s": time.perf_counter() - fit_start
                        }
                        for name, extrapolation in (("speed limit", SPEED_LIMIT), ("power LCB", POWER)):
                            envelope = fit_safe_alpha(
                                evidence, settings=SafeAlphaSettings(extrapolation=extrapolation), central_model=mlp
                            )
                            row[f"safe around the MLP, {name}"] = score(envelope, truth, speed_range)
                    rows.append(row)
                    print(law_name, range_name, scenario, seed, flush=True)
    result = {
        "command": " ".join(["python bench/bench_safe_alpha.py", *(sys.argv[1:] if argv is None else argv)]),
        "beyond_up_to_m_s": BEYOND,
        "summary": summarise(rows),
        "rows": rows,
        "wall_time_s": round(time.perf_counter() - started, 1),
        "machine": {
            "cpus": os.cpu_count(),
            "loadavg_1_5_15_at_start": load,
            "loadavg_1_5_15_at_end": [round(x, 2) for x in os.getloadavg()],
        },
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    for method, ranges in result["summary"].items():
        for range_name, s in ranges.items():
            print(f"{method:38s} {range_name:16s} {json.dumps(s)}")
    return result


if __name__ == "__main__":
    main()
