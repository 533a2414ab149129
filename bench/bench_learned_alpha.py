"""Benchmark: alpha(v) learned from heard slips on the simulated workcell vs the simulator's alpha_true.

The core pipeline without ROS: for each line setting of the grid (config-like below), 5
object-free trials (noise reference), 3 held-out object-free trials (threshold) and 5
object trials on the 0.5 m line; onsets from the offline detector ('profile'); alpha samples
from the planned Ruckig profile at t_sliding; the MLP trained on them; RMSE against
VibrationModel.alpha_true over the trained speed range. PLA (mu_s 0.21) and glass (0.17).

Run:  .venv/bin/python bench/bench_learned_alpha.py
Writes bench/results/learned_alpha.json and bench/results/fig5_alpha_<material>.png.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from tray_transport.data.collection import line_joint_trajectory, straight_line_profile
from tray_transport.hearing.onset import OnsetDetector, sliding_features
from tray_transport.learning.alpha_model import plot_alpha, train_alpha
from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import TrayRobot, level_tray_pose
from tray_transport.sim.tray_physics import VibrationModel
from tray_transport.sim.workcell import run_trial

RESULTS = Path(__file__).resolve().parent / "results"
LINE = ((0.20, 0.60, 0.20), (-0.30, 0.60, 0.20))
ACCELERATIONS = (1.0, 1.5, 2.0, 2.5)  # m/s^2
JERKS = (1.0, 4.0, 7.0, 10.0)  # m/s^3
OBJECTS = {
    "PLA": TransportedObject("cube", (0.0, 0.0, 0.025), 0.21, 0.1, "PLA"),
    "glass": TransportedObject("small_glass", (0.0, 0.0, 0.04), 0.17, 0.15, "glass"),
}
FS = 44100


def main() -> dict:
    robot = TrayRobot()
    seed = robot.ik_tray_nearest(level_tray_pose(LINE[0]), seed=[1.46, -2.49, -1.75, -0.48, -1.57, -3.03])
    vibration = VibrationModel()
    start = time.perf_counter()
    report = {"materials": {}}
    for material, obj in OBJECTS.items():
        samples = []
        for a_lim in ACCELERATIONS:
            for j_lim in JERKS:
                profile = straight_line_profile(*LINE, a_lim, j_lim)
                trajectory = line_joint_trajectory(robot, profile, seed)
                # B023: run is called in this iteration only, with this iteration's trajectory.
                run = lambda objects, s: run_trial(robot, trajectory, seed, objects, s, vibration)  # noqa: E731, B023
                until = float(profile.times[np.argmax(profile.speed())])
                detector = OnsetDetector.calibrate(
                    "profile",
                    [(t.audio, t.audio_start) for t in (run([], s) for s in range(1, 6))],
                    [(t.audio, t.audio_start) for t in (run([], s) for s in range(11, 14))],
                    FS,
                    np.arange(0.0, profile.duration, 0.002),
                    until,
                )
                for s in range(21, 26):
                    trial = run([obj], s)
                    found = detector.onset(trial.audio, trial.audio_start, until)
                    if found is not None:
                        features = sliding_features(profile, found, obj.mu_s)
                        samples.append((float(np.linalg.norm(features.velocity)), features.alpha, a_lim, j_lim))
        speeds = np.array([x[0] for x in samples])
        alphas = np.array([x[1] for x in samples])
        trained = train_alpha(
            speeds,
            alphas,
            name=material.lower(),
            material=material,
            mu_s=obj.mu_s,
            provenance="bench_learned_alpha simulation",
            seed=0,
        )
        model = trained.exported()
        grid = np.linspace(speeds.min(), speeds.max(), 100)
        truth = vibration.alpha_true(grid, obj.mu_s)
        rmse = float(np.sqrt(np.mean((model(grid)[0] - truth) ** 2)))
        plot_alpha(
            speeds,
            alphas,
            model,
            RESULTS / f"fig5_alpha_{material}.png",
            f"learned alpha(v), simulated {material} (mu_s {obj.mu_s})",
            lambda v: vibration.alpha_true(v, obj.mu_s),  # noqa: B023 (called by plot_alpha, in this iteration)
        )
        report["materials"][material] = {
            "mu_s": obj.mu_s,
            "slip_samples": len(samples),
            "speed_range_m_s": [round(float(speeds.min()), 3), round(float(speeds.max()), 3)],
            "rmse_vs_alpha_true": round(rmse, 4),
            "validation_rmse": round(trained.info.validation_rmse, 4),
            "alpha_at": {f"{v:.1f} m/s": round(float(model(np.array([v]))[0][0]), 3) for v in (0.2, 0.4, 0.6, 0.8)},
            "alpha_true_at": {
                f"{v:.1f} m/s": round(float(vibration.alpha_true(v, obj.mu_s)), 3) for v in (0.2, 0.4, 0.6, 0.8)
            },
        }
        print(material, json.dumps(report["materials"][material]), flush=True)
    report.update(
        benchmark="alpha(v) learned from simulated heard slips vs alpha_true",
        grid={"a_lim_m_s2": ACCELERATIONS, "j_lim_m_s3": JERKS, "trials_per_setting": "5 free + 3 held-out + 5 object"},
        target_rmse=0.05,
        wall_time_s=round(time.perf_counter() - start, 1),
        command="python bench/bench_learned_alpha.py",
        date=time.strftime("%Y-%m-%d"),
    )
    (RESULTS / "learned_alpha.json").write_text(json.dumps(report, indent=2) + "\n")
    return report


if __name__ == "__main__":
    main()
