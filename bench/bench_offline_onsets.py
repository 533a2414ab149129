"""Benchmark: the offline slip-onset pipeline against the simulator's ground truth.

For each line setting (acceleration and jerk limits; the paper's 0.5 m line, PLA cube,
mu_s 0.21): 5 object-free trials build the noise reference, 3 held-out object-free trials
set the threshold, 5 object trials are scored against the ground-truth slip onset, and 5
more object-free trials count false alarms. Both noise methods ('profile': our
per-(time, frequency) profile; 'stationary': noisereduce's stationary gating with the
object-free trials as y_noise). Also writes a Fig. 3-like PNG of the paper's setting.

Run:  .venv/bin/python bench/bench_offline_onsets.py
Writes bench/results/offline_onsets.json and bench/results/fig3_onset.png.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from tray_transport.data.collection import line_joint_trajectory, straight_line_profile
from tray_transport.hearing.onset import OnsetDetector, sliding_features
from tray_transport.hearing.spectrogram import plot_onset, trial_spectrogram
from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import TrayRobot, level_tray_pose
from tray_transport.sim.tray_physics import VibrationModel
from tray_transport.sim.workcell import run_trial

RESULTS = Path(__file__).resolve().parent / "results"
LINE = ((0.20, 0.60, 0.20), (-0.30, 0.60, 0.20))
CUBE = TransportedObject("cube", (0.0, 0.0, 0.025), 0.21, 0.1, "PLA")
SETTINGS = [(2.5, 10.0), (2.5, 4.0), (2.0, 10.0), (2.0, 4.0), (1.5, 10.0), (2.25, 7.0)]
FS = 44100


def main() -> dict:
    robot = TrayRobot()
    seed = robot.ik_tray_nearest(level_tray_pose(LINE[0]), seed=[1.46, -2.49, -1.75, -0.48, -1.57, -3.03])
    vibration = VibrationModel()
    rows = {"profile": [], "stationary": []}
    false_alarms = {"profile": 0, "stationary": 0}
    free_checked = 0
    start = time.perf_counter()
    for a_lim, j_lim in SETTINGS:
        profile = straight_line_profile(*LINE, a_lim, j_lim)
        trajectory = line_joint_trajectory(robot, profile, seed)
        trials = {
            name: [run_trial(robot, trajectory, seed, objects, s, vibration) for s in seeds]
            for name, objects, seeds in (
                ("noise", [], range(1, 6)),
                ("held_out", [], range(11, 14)),
                ("objects", [CUBE], range(21, 26)),
                ("free", [], range(31, 36)),
            )
        }
        free_checked += len(trials["free"])
        bins = np.arange(0.0, profile.duration, 0.002)
        until = float(profile.times[np.argmax(profile.speed())])
        for method in rows:
            detector = OnsetDetector.calibrate(
                method,
                [(t.audio, t.audio_start) for t in trials["noise"]],
                [(t.audio, t.audio_start) for t in trials["held_out"]],
                FS,
                bins,
                until,
            )
            for trial in trials["objects"]:
                truth = trial.truth[0]
                found = detector.onset(trial.audio, trial.audio_start, until)
                first = next((t for t in truth.slip_onsets if t <= until), None)
                rows[method].append(
                    {
                        "a_lim": a_lim,
                        "j_lim": j_lim,
                        "truth_onset_s": first,
                        "displacement_mm": round(truth.final_displacement_mm, 3),
                        "found_onset_s": found,
                        "alpha": None if found is None else round(sliding_features(profile, found, CUBE.mu_s).alpha, 4),
                    }
                )
            false_alarms[method] += sum(
                detector.onset(t.audio, t.audio_start, until) is not None for t in trials["free"]
            )
            if method == "profile" and (a_lim, j_lim) == (2.5, 10.0):
                trial = trials["objects"][0]
                plot_onset(
                    trial_spectrogram(method, trial.audio, trial.audio_start, FS, bins),
                    profile,
                    detector.onset(trial.audio, trial.audio_start, until),
                    RESULTS / "fig3_onset.png",
                    "simulated PLA cube, 0.5 m line, a_lim 2.5 m/s^2, j_lim 10 m/s^3",
                )
    summary = {}
    for method, items in rows.items():
        slid = [r for r in items if r["truth_onset_s"] is not None and r["displacement_mm"] >= 0.5]
        errors = [abs(r["found_onset_s"] - r["truth_onset_s"]) * 1e3 for r in slid if r["found_onset_s"] is not None]
        summary[method] = {
            "object_trials": len(items),
            "slid_at_least_0.5_mm": len(slid),
            "recall": round(len(errors) / len(slid), 3) if slid else None,
            "onset_error_median_ms": round(float(np.median(errors)), 2) if errors else None,
            "onset_error_p95_ms": round(float(np.percentile(errors, 95)), 2) if errors else None,
            "false_alarms": f"{false_alarms[method]} of {free_checked} object-free trials",
        }
    report = {
        "benchmark": "offline slip onsets vs the simulator's ground truth (PLA cube, mu_s 0.21)",
        "settings": [{"a_lim": a, "j_lim": j} for a, j in SETTINGS],
        "summary": summary,
        "trials": rows,
        "wall_time_s": round(time.perf_counter() - start, 1),
        "command": "python bench/bench_offline_onsets.py",
        "date": time.strftime("%Y-%m-%d"),
    }
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "offline_onsets.json").write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(summary, indent=2))
    return report


if __name__ == "__main__":
    main()
