"""Benchmark: the online refresh (learning.online_refresh) warm-started against a cold retraining.

Per seed: 30 collection slips at 0.15-0.9 m/s and 20 of the cell's own transports at 0.9-1.3 m/s, of
the simulator's law (sim.tray_physics.VibrationModel, mu_s 0.21) + 0.01 noise. The model in force was
trained cold on the 30 (1500 epochs, the trainer's default). Its refresh on all 50 is timed
warm-started (RefreshSettings.epochs, 300 by default) and cold (1500 epochs from scratch), the whole
pipeline each (MLP, held-out validation, safe alpha, evidence check): wall time, the MLP's RMSE to
the truth over 0.15-1.3 m/s, and the published alpha's largest excess over the truth at the 20 new
slips' speeds (> 0: more friction claimed than there is).

Run:  .venv/bin/python bench/bench_online_refresh.py [--seeds 5] [--warm-epochs 300]
Writes bench/results/online_refresh.json (with the command, the machine and its load average).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from tray_transport.learning.event_log import LoggedSlip
from tray_transport.learning.online_refresh import CurrentModel, RefreshSettings, refresh
from tray_transport.learning.training import FitSettings, fit_model, select_events
from tray_transport.physics.friction import STANDARD_GRAVITY
from tray_transport.sim.tray_physics import VibrationModel

RESULTS = Path(__file__).resolve().parent / "results"
MU_S = 0.21
TRUTH = VibrationModel()


def slips(n: int, low: float, high: float, rng: np.random.Generator, background: str, first: int) -> list[LoggedSlip]:
    speeds = rng.uniform(low, high, n)
    alphas = TRUTH.alpha_true(speeds, MU_S) + 0.01 * rng.standard_normal(n)
    return [
        LoggedSlip(
            first + i,
            first + i,
            "cube",
            "PLA",
            MU_S,
            float(v),
            float(a) * MU_S * STANDARD_GRAVITY,
            float(a),
            5.0,
            background=background,
        )
        for i, (v, a) in enumerate(zip(speeds, alphas))
    ]


def run(seed: int, warm_epochs: int) -> dict:
    rng = np.random.default_rng(seed)
    collection = slips(30, 0.15, 0.9, rng, "rehearsed", 0)
    operation = slips(20, 0.9, 1.3, rng, "motion", 1000)
    fit = FitSettings(epochs=1500, seed=seed)
    v1, _ = fit_model(
        select_events(collection, "PLA", MU_S),
        name="pla",
        material="PLA",
        mu_s=MU_S,
        version=1,
        provenance="bench",
        settings=fit,
        events_in_log=30,
    )
    events = collection + operation
    grid = np.linspace(0.15, 1.3, 116)
    new_speeds = np.array([e.speed for e in operation])
    out = {"seed": seed}
    for kind in ("warm", "cold"):
        start = time.perf_counter()
        if kind == "warm":
            result = refresh(CurrentModel(v1, 30), events, 2, RefreshSettings(20, warm_epochs, fit=fit))
            model, outcome = result.model, result.outcome.name
        else:
            model, _ = fit_model(
                select_events(events, "PLA", MU_S),
                name="pla",
                material="PLA",
                mu_s=MU_S,
                version=2,
                provenance="bench",
                settings=fit,
                events_in_log=50,
            )
            outcome = "TRAINED"
        wall = time.perf_counter() - start
        entry = {"wall_s": round(wall, 3), "outcome": outcome}
        if model is not None:
            entry["mlp_rmse_to_truth"] = float(
                np.sqrt(np.mean((model.network()(grid)[0] - TRUTH.alpha_true(grid, MU_S)) ** 2))
            )
            excess = model.exported()(new_speeds)[0] - TRUTH.alpha_true(new_speeds, MU_S)
            entry["published_max_excess_at_new_slips"] = float(np.max(excess))
            entry["validation_rmse"] = model.info.validation_rmse
        out[kind] = entry
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--warm-epochs", type=int, default=dataclasses.fields(RefreshSettings)[1].default)
    args = parser.parse_args()
    load_before = os.getloadavg()
    runs = [run(seed, args.warm_epochs) for seed in range(args.seeds)]
    summary = {
        kind: {
            "median_wall_s": float(np.median([r[kind]["wall_s"] for r in runs])),
            "mean_mlp_rmse_to_truth": float(np.mean([r[kind].get("mlp_rmse_to_truth", np.nan) for r in runs])),
            "worst_published_excess": float(
                np.max([r[kind].get("published_max_excess_at_new_slips", np.nan) for r in runs])
            ),
            "outcomes": [r[kind]["outcome"] for r in runs],
        }
        for kind in ("warm", "cold")
    }
    report = {
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "machine": f"{platform.node()} {platform.processor() or platform.machine()}, {os.cpu_count()} cores",
        "load_average_before": load_before,
        "load_average_after": os.getloadavg(),
        "warm_epochs": args.warm_epochs,
        "summary": summary,
        "runs": runs,
    }
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "online_refresh.json").write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps({"load": load_before, "summary": summary}, indent=2))


if __name__ == "__main__":
    main()
