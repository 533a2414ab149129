"""Benchmark: hearing slides on motions the detector was not calibrated on, with two microphones.

Motions (bench/hearing/motions.py, cached): calibration = the collection grid's lines (10) + 16
random Ruckig lines + 32 planner transports (object-free, seed 1); test = 24 other random lines + 48
other planner transports (seed 2), none of them in the calibration. Objects on the test motions
and their tray physics: bench/scenarios.py (vibration alpha_true falling with speed; slides as
the tray physics computes them).

Microphones: 'sim' = tray_transport.sim.contact_mic with config/contact_mic_realistic.yaml
(what the detector was tuned on: parameters chosen on the separate dev motions, seed 3); 'independent'
= bench/independent_mic.py (other code, other spectra, never used for tuning). Each is calibrated
on its own object-free audio of the calibration motions (44.1 kHz, and 48 kHz for the 48 kHz
condition), then heard on the test motions:
- slides at SBR +10, 0, -5, -10 dB (2-12 kHz over the first slip episode), at 0 dB with the gain
  +3 / -3 dB against calibration, at 0 dB at 48 kHz;
- object-free executions with the same objects declared (the gate as in operation): clean, with
  one knock, with one burst, and clean at +3 / -3 dB gain.
Each condition `--reps` times with other audio seeds (the run-to-run spread). Also the streaming
detector's speed (1024-frame chunks, one thread) and, with --study, recall and false alarms
against the seconds of calibration audio; with --legacy, the new detector on the project's
original microphone over the collection grid (the existing online/offline figures' setting).

Run:  PYTHONPATH=. .venv/bin/python bench/bench_hearing.py [--reps 2] [--study] [--legacy]
Writes bench/results/hearing.json (and hearing_trials.json, every trial's outcome).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repository: bench.hearing

import numpy as np  # noqa: E402

from bench.hearing.harness import listen, score, summarise  # noqa: E402
from bench.hearing.independent_mic import GeneratorConfig, IndependentMic  # noqa: E402
from bench.hearing.motions import motion_set  # noqa: E402
from bench.hearing.scenarios import PHYSICS_LEAD_S, PHYSICS_TAIL_S, objects_for, physics_for  # noqa: E402
from tray_transport.hearing.detector_settings import DetectorSettings  # noqa: E402
from tray_transport.hearing.motion_calibration import (  # noqa: E402
    LEAD_S,
    TAIL_S,
    calibrate,
    calibration_execution,
)
from tray_transport.hearing.motion_state import bin_times, motion_states  # noqa: E402
from tray_transport.model.robot import TrayRobot  # noqa: E402
from tray_transport.resources import CONFIG_DIR  # noqa: E402
from tray_transport.sim.contact_mic import ContactMicConfig  # noqa: E402
from tray_transport.sim.slip_trial import render_sim_trial, simulate_physics  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
SIM_CONFIG = CONFIG_DIR / "contact_mic_realistic.yaml"


class SimMicrophone:
    """The project's synthetic microphone (what the detector was tuned on)."""

    name = "sim"

    def __init__(self, sample_rate: int):
        config = ContactMicConfig.load(SIM_CONFIG)
        # Knocks and bursts are placed by the benchmark, not drawn at the config's rates.
        self.config = dataclasses.replace(config, sample_rate=sample_rate, knock_rate_hz=0.0, noise_burst_rate_hz=0.0)
        self.sample_rate = sample_rate

    def render(self, motion, physics, seed, sbr_db=None, gain_db=0.0, knock=None, burst=None):
        rng = np.random.default_rng([seed, 7])
        knocks = [] if knock is None else [(knock, float(np.exp(rng.uniform(*np.log(self.config.knock_peak)))))]
        bursts = (
            []
            if burst is None
            else [
                (
                    burst,
                    float(rng.uniform(*self.config.noise_burst_duration_s)),
                    float(np.exp(rng.uniform(*np.log(self.config.noise_burst_rms)))),
                )
            ]
        )
        config = dataclasses.replace(self.config, gain_db=self.config.gain_db + gain_db)
        trial = render_sim_trial(physics, config, seed, sbr_db, knocks, bursts)
        return trial.audio, trial.audio_start, {"transient": bool(config.burst_gain > 0)}


class IndependentMicrophone:
    """bench/independent_mic.py (never tuned on)."""

    name = "independent"

    def __init__(self, sample_rate: int):
        self.generator = IndependentMic(GeneratorConfig(sample_rate=sample_rate))
        self.sample_rate = sample_rate

    def render(self, motion, physics, seed, sbr_db=None, gain_db=0.0, knock=None, burst=None):
        audio, start, info = self.generator.render(
            motion.executed,
            physics,
            seed,
            sbr_db,
            [] if knock is None else [knock],
            [] if burst is None else [burst],
            gain_db=gain_db,
        )
        first = physics.first_onset()
        return (
            audio,
            start,
            {"transient": bool(first is not None and any(abs(t - first) < 1e-9 for t in info["ticks"]))},
        )


MICROPHONES = {"sim": SimMicrophone, "independent": IndependentMicrophone}


def calibrate_on(microphone, robot, motions, seed: int, settings: DetectorSettings, limit: int | None = None):
    executions = []
    for k, motion in enumerate(motions[:limit]):
        physics = simulate_physics(robot, motion.executed, [], lead=PHYSICS_LEAD_S, tail=PHYSICS_TAIL_S)
        audio, start, _ = microphone.render(motion, physics, seed + k)
        executions.append(calibration_execution(robot, motion.executed, audio, start, microphone.sample_rate))
    return calibrate(executions, settings), executions


def run_condition(
    name,
    microphone,
    calibration,
    robot,
    test,
    physics,
    free_physics,
    states,
    reps,
    seed,
    timing,
    slip=True,
    sbr_db=None,
    gain_db=0.0,
    event=None,
):
    """Outcomes of one condition over the test motions and repetitions."""
    outcomes, records = [], []
    for rep in range(reps):
        rng = np.random.default_rng([seed, rep, 17])
        for k, motion in enumerate(test):
            run = physics[k] if slip else free_physics[k]
            when = float(rng.uniform(0.0, motion.duration))
            trial_seed = int(seed * 100_000 + rep * 1000 + k)
            audio, start, info = microphone.render(
                motion,
                run,
                trial_seed,
                sbr_db,
                gain_db,
                knock=when if event == "knock" else None,
                burst=when if event == "burst" else None,
            )
            heard = listen(
                calibration,
                robot,
                motion.executed,
                run.objects or objects_for(motion, k),
                audio,
                start,
                microphone.sample_rate,
                states=states[k],
            )
            outcome = score(heard, run)
            outcomes.append(outcome)
            timing["feeds"].extend(heard.feed_seconds)
            timing["cpu_s"] += sum(heard.feed_seconds)
            timing["audio_s"] += heard.audio_seconds
            if heard.decision_feed_seconds is not None:
                timing["decision_feeds"].append(heard.decision_feed_seconds)
            records.append(
                {
                    "condition": name,
                    "rep": rep,
                    "motion": motion.name,
                    "kind": motion.kind,
                    "outcome": outcome.kind,
                    "onset_error_ms": None if outcome.onset_error_s is None else round(outcome.onset_error_s * 1e3, 2),
                    "alpha_error": None if outcome.alpha_error is None else round(outcome.alpha_error, 4),
                    "confidence": None if outcome.confidence is None else round(outcome.confidence, 3),
                    "transient": info["transient"],
                    "event_at": None if event is None else round(when, 3),
                    "rejected": [why.split(":")[0] for _, why in heard.detector.rejected],
                }
            )
    summary = summarise(outcomes)
    # Onset errors of slides heard with and without a breakaway transient at their onset.
    for flag in (True, False):
        errors = [abs(r["onset_error_ms"]) for r in records if r["outcome"] == "hit" and r["transient"] is flag]
        summary[f"onset_error_median_ms_{'with' if flag else 'without'}_transient"] = (
            round(float(np.median(errors)), 2) if errors else None
        )
        summary[f"heard_{'with' if flag else 'without'}_transient"] = len(errors)
    per_rep = []
    for rep in range(reps):
        part = [o for o, r in zip(outcomes, records) if r["rep"] == rep]
        s = summarise(part)
        per_rep.append({k: s[k] for k in ("recall", "onset_error_median_ms", "onset_error_p95_ms", "false_alarms")})
    summary["per_rep"] = per_rep
    return summary, records


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--reps", type=int, default=2)
    parser.add_argument("--test-motions", type=int, default=0, help="use the first N test motions (0: all)")
    parser.add_argument("--microphones", nargs="+", default=["sim", "independent"], choices=list(MICROPHONES))
    parser.add_argument("--study", action="store_true", help="performance against seconds of calibration audio")
    parser.add_argument("--legacy", action="store_true", help="the original microphone over the collection grid")
    parser.add_argument("--conditions", nargs="+", default=None, help="run only these conditions (default: all)")
    parser.add_argument("--dev", action="store_true", help="the dev motions (seed 3, for tuning) instead of the test")
    parser.add_argument("--set", nargs="*", default=[], metavar="NAME=VALUE", help="detector settings to change")
    parser.add_argument("--out", default=str(RESULTS / "hearing.json"))
    args = parser.parse_args(argv)
    started = time.time()
    robot = TrayRobot()
    fields = {f.name: f.type for f in dataclasses.fields(DetectorSettings)}
    changes = dict(item.split("=", 1) for item in args.set)
    settings = DetectorSettings.from_dict(
        {k: (v if fields[k] == "str" else int(v) if fields[k] == "int" else float(v)) for k, v in changes.items()}
    )
    calibration_motions = motion_set("calibration", lines=16, arcs=32, seed=1, with_grid=True)
    test = motion_set("dev", lines=12, arcs=28, seed=3) if args.dev else motion_set("test", lines=24, arcs=48, seed=2)
    if args.test_motions:  # evenly spread over the set (lines first, then planner motions)
        test = [test[int(i)] for i in np.linspace(0, len(test) - 1, args.test_motions).round().astype(int)]
    physics = [physics_for(robot, m, objects_for(m, k)) for k, m in enumerate(test)]
    free_physics = [simulate_physics(robot, m.executed, [], lead=PHYSICS_LEAD_S, tail=PHYSICS_TAIL_S) for m in test]
    for run, m, k in zip(free_physics, test, range(len(test))):
        run.objects = objects_for(m, k)  # declared on the tray, never slide: the gate as in operation
    states = [
        motion_states(robot, m.executed, bin_times(m.duration, LEAD_S, TAIL_S), objects_for(m, k))
        for k, m in enumerate(test)
    ]
    report = {
        "benchmark": "slip detector on held-out motions (tray_transport.hearing.slip_detector)",
        "command": " ".join([Path(sys.executable).name] + sys.argv),
        "date": time.strftime("%Y-%m-%d %H:%M:%S %z"),
        "cpu_count": os.cpu_count(),
        "load_average_start": list(os.getloadavg()),
        "python": platform.python_version(),
        "machine": platform.machine(),
        "processor": _cpu_model(),
        "settings": settings.to_dict(),
        "motions": {
            "calibration": len(calibration_motions),
            "test": len(test),
            "test_slid_at_least_0.5_mm": int(sum(p.slid for p in physics)),
            "test_kinds": {kind: sum(m.kind == kind for m in test) for kind in ("random_line", "planner_arc")},
        },
        "microphones": {},
    }
    all_records = []
    timing = {"feeds": [], "decision_feeds": [], "cpu_s": 0.0, "audio_s": 0.0}
    for mic_name in args.microphones:
        entry = {}
        clock = time.perf_counter()
        microphone = MICROPHONES[mic_name](44100)
        calibration, executions = calibrate_on(microphone, robot, calibration_motions, 1, settings)
        entry["calibration"] = {
            **calibration.summary,
            "wall_s": round(time.perf_counter() - clock, 1),
            "threshold": calibration.normalisation.threshold,
        }
        conditions = {}
        plan = [
            ("sbr+10", dict(sbr_db=10.0), 10),
            ("sbr0", dict(sbr_db=0.0), 11),
            ("sbr-5", dict(sbr_db=-5.0), 12),
            ("sbr-10", dict(sbr_db=-10.0), 13),
            ("sbr0_gain+3", dict(sbr_db=0.0, gain_db=3.0), 14),
            ("sbr0_gain-3", dict(sbr_db=0.0, gain_db=-3.0), 15),
            ("free", dict(slip=False), 16),
            ("free_knock", dict(slip=False, event="knock"), 17),
            ("free_burst", dict(slip=False, event="burst"), 18),
            ("free_gain+3", dict(slip=False, gain_db=3.0), 19),
            ("free_gain-3", dict(slip=False, gain_db=-3.0), 20),
            ("sbr0_48k", dict(sbr_db=0.0), 40),
            ("free_48k", dict(slip=False), 41),
        ]
        plan = [step for step in plan if args.conditions is None or step[0] in args.conditions]
        heard_by = {44100: (microphone, calibration)}
        if any(name.endswith("_48k") for name, _, _ in plan):
            microphone48 = MICROPHONES[mic_name](48000)
            heard_by[48000] = (microphone48, calibrate_on(microphone48, robot, calibration_motions, 1, settings)[0])
        for name, options, seed in plan:
            mic, calibrated = heard_by[48000 if name.endswith("_48k") else 44100]
            summary, records = run_condition(
                name, mic, calibrated, robot, test, physics, free_physics, states, args.reps, seed, timing, **options
            )
            conditions[name] = summary
            all_records += [{"microphone": mic_name, **r} for r in records]
            shown = ("recall", "onset_error_median_ms", "onset_error_p95_ms", "false_alarms", "alpha_error_median")
            print(mic_name, name, {k: summary[k] for k in shown}, flush=True)
        free_names = ("free", "free_knock", "free_burst")
        free_names = [n for n in free_names if n in conditions]
        entry["false_alarm_rate_object_free"] = round(
            sum(conditions[n]["false_alarms"] for n in free_names)
            / max(1, sum(conditions[n]["executions_without_slip"] for n in free_names)),
            4,
        )
        entry["conditions"] = conditions
        if args.study:
            entry["calibration_study"] = calibration_study(
                microphone, robot, calibration_motions, test, physics, free_physics, states, settings, timing
            )
        entry["wall_s"] = round(time.perf_counter() - clock, 1)
        report["microphones"][mic_name] = entry
    feeds = np.array(timing["feeds"]) * 1e3
    report["speed"] = {
        "chunk_frames": 1024,
        "threads": 1,
        "cpu_s": round(timing["cpu_s"], 2),
        "audio_s": round(timing["audio_s"], 1),
        "real_time_factor": round(timing["audio_s"] / max(timing["cpu_s"], 1e-9), 1),
        "chunk_ms_median": round(float(np.median(feeds)), 3),
        "chunk_ms_p95": round(float(np.percentile(feeds, 95)), 3),
        "chunk_ms_max": round(float(feeds.max()), 3),
        "deciding_chunk_ms_p95": round(float(np.percentile(np.array(timing["decision_feeds"]) * 1e3, 95)), 3)
        if timing["decision_feeds"]
        else None,
    }
    if args.legacy:
        report["legacy_collection_grid"] = legacy(robot, calibration_motions[:32], settings)
    report["load_average_end"] = list(os.getloadavg())
    report["wall_s"] = round(time.time() - started, 1)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=1) + "\n")
    (out.parent / (out.stem + "_trials.json")).write_text(json.dumps(all_records) + "\n")
    print(json.dumps({k: v for k, v in report.items() if k != "microphones"}, indent=1))
    return report


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def calibration_study(microphone, robot, calibration_motions, test, physics, free_physics, states, settings, timing):
    """Recall, onset error and false alarms against the object-free audio calibrated on (a shuffled subset)."""
    order = np.random.default_rng(3).permutation(len(calibration_motions))
    shuffled = [calibration_motions[i] for i in order]
    rows = []
    half = test[: max(12, len(test) // 2)]
    n = len(half)
    for count in (6, 12, 24, 48, len(shuffled)):
        calibration, executions = calibrate_on(microphone, robot, shuffled, 1, settings, limit=count)
        row = {
            "executions": count,
            "audio_s": calibration.summary["audio_s"],
            "motion_s": calibration.summary["motion_s"],
        }
        for name, options in (
            ("sbr0", dict(sbr_db=0.0)),
            ("sbr-5", dict(sbr_db=-5.0)),
            ("free", dict(slip=False)),
            ("free_knock", dict(slip=False, event="knock")),
            ("free_burst", dict(slip=False, event="burst")),
        ):
            summary, _ = run_condition(
                name,
                microphone,
                calibration,
                robot,
                half,
                physics[:n],
                free_physics[:n],
                states[:n],
                1,
                60,
                timing,
                **options,
            )
            row[name] = {
                k: summary[k]
                for k in (
                    "recall",
                    "onset_error_median_ms",
                    "onset_error_p95_ms",
                    "false_alarms",
                    "executions_without_slip",
                )
            }
        rows.append(row)
        print("study", microphone.name, count, row, flush=True)
    return rows


def legacy(robot, grid_motions, settings):
    """The new detector on the original synthetic microphone (tray_transport.sim.contact_mic defaults) over the grid."""
    from tray_transport.model.objects import TransportedObject
    from tray_transport.sim.contact_mic import ContactMicConfig as Config

    config = Config()  # the original microphone: its new sources are off by default

    class Original:
        name = "original"
        sample_rate = 44100

        def render(self, motion, physics, seed, sbr_db=None, gain_db=0.0, knock=None, burst=None):
            trial = render_sim_trial(physics, config, seed)
            return trial.audio, trial.audio_start, {"transient": True}

    microphone = Original()
    calibration, _ = calibrate_on(microphone, robot, grid_motions, 500, settings)
    cube = [TransportedObject("cube", (0.0, 0.0, 0.025), 0.21, 0.1, "PLA")]
    physics = [physics_for(robot, m, cube) for m in grid_motions]
    free = [simulate_physics(robot, m.executed, [], lead=PHYSICS_LEAD_S, tail=PHYSICS_TAIL_S) for m in grid_motions]
    for run in free:
        run.objects = cube
    states = [motion_states(robot, m.executed, bin_times(m.duration, LEAD_S, TAIL_S), cube) for m in grid_motions]
    timing = {"feeds": [], "decision_feeds": [], "cpu_s": 0.0, "audio_s": 0.0}
    slips, _ = run_condition(
        "grid_cube", microphone, calibration, robot, grid_motions, physics, free, states, 3, 70, timing
    )
    quiet, _ = run_condition(
        "grid_free", microphone, calibration, robot, grid_motions, physics, free, states, 3, 71, timing, slip=False
    )
    return {
        "note": "calibrated on object-free executions of the same 32 grid lines (other seeds), as the collection does",
        "cube": slips,
        "object_free": quiet,
    }


if __name__ == "__main__":
    main()
