"""Benchmark: hearing the slide across the data-collection grid, online and offline, vs ground truth.

Runs `tray-transport collect`'s GridCollector on the mock workcell in fast mode (driver with
physics and microphone, slip_detector_node, each in its own process on loopback DDS) over
config/collection.yaml's lines (its planner arcs left out) with object-free checks added: per setting and direction, 5
object-free executions calibrate the detector, `--checks` more count false alarms, then 5
with the PLA cube (mu_s 0.21) and 5 with the small glass (0.17). Measured:

- online (slip_detector_node on /slip_events): onset error against the simulator's first slip
  onset, recall on executions where the object slid >= 0.5 mm before the planned peak speed
  (the detector listens up to it, as the paper), false alarms on the checks; its CPU time
  against the audio it processed (real-time factor, with all its ROS traffic), and the wall
  time from the arrival of the chunk that completes an onset to the arrival of its event, both
  seen by this process's subscriber;
- offline, from the recorded bags (tray_transport.hearing.onset.OnsetDetector, both noise
  methods): noise from the 5 calibration executions, threshold from the first half of the
  checks, false alarms on the other half;
- the detector core alone (StreamingOnset fed 1024-frame chunks) on one core: real-time factor.

Run:  .venv/bin/python bench/bench_online_detector.py [--quick] [--checks 4] [--out DIR]
Writes bench/results/online_detector.json (or online_detector_quick.json).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import yaml

RESULTS = Path(__file__).resolve().parent / "results"
SLID_MM = 0.5


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime + stime


def collect_online(grid_path: Path, out: Path) -> dict:
    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from tray_transport_interfaces.msg import AudioChunk, SlipEvent

    from tray_transport.apps.collect import GridCollector
    from tray_transport.data.collection import CollectionGrid
    from tray_transport.ros.driver_client import spin_in_background
    from tray_transport.ros.environment import isolated_ros_environment
    from tray_transport.ros.processes import NodeProcesses, start_simulated_workcell

    isolated_ros_environment()
    processes = NodeProcesses(out / "logs")
    # The objects are made to slide: the driver's friction check is off, as in the demo.
    audio_topic = start_simulated_workcell(
        processes, out, fast=True, driver_parameters={"reject_friction_violations": False}
    )
    detector_pid = processes.processes["slip_detector"].pid
    rclpy.init()
    node = rclpy.create_node("bench_online_detector", parameter_overrides=[Parameter("use_sim_time", value=True)])
    executor, _ = spin_in_background(node)
    lock = threading.Lock()
    chunks, events = [], []  # (monotonic arrival s, first_sample_index, frames) / (monotonic arrival s, onset ns)

    def on_chunk(msg):
        with lock:
            chunks.append((time.monotonic(), msg.first_sample_index, len(msg.data) // max(1, msg.channels)))

    def on_event(msg):
        with lock:
            events.append((time.monotonic(), msg.onset_time.sec * 10**9 + msg.onset_time.nanosec))

    node.create_subscription(
        AudioChunk, audio_topic, on_chunk, QoSProfile(depth=500, reliability=qos_profile_sensor_data.reliability)
    )
    node.create_subscription(
        SlipEvent, "/slip_events", on_event, QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    )
    try:
        collector = GridCollector(
            node,
            CollectionGrid.load(grid_path),
            out,
            audio_topic=audio_topic,
            mock=True,
            progress=lambda line: print(line, flush=True),
        )
        cpu_before = cpu_seconds(detector_pid)
        summary = collector.run()
        cpu_after = cpu_seconds(detector_pid)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
        processes.stop_all()
    with lock:
        return {
            "summary": summary,
            "detector_cpu_s": cpu_after - cpu_before,
            "chunks": chunks,
            "events": events,
            "audio_topic": "/" + audio_topic.lstrip("/"),  # as the bags name it (this process is in the root namespace)
        }


def event_latencies_ms(chunks, events) -> list[float]:
    """Per event: its arrival minus the arrival of the latest chunk received before it (the one that completed it)."""
    arrivals = np.array([c[0] for c in chunks])
    latencies = []
    for arrival, _ in events:
        before = arrivals[arrivals <= arrival]
        if len(before):
            latencies.append((arrival - before.max()) * 1e3)
    return latencies


def stats(values, unit_scale=1.0) -> dict:
    if not values:
        return {"n": 0}
    values = np.asarray(values) * unit_scale
    return {
        "n": int(len(values)),
        "median": round(float(np.median(values)), 2),
        "p95": round(float(np.percentile(values, 95)), 2),
        "max": round(float(values.max()), 2),
    }


def onset_metrics(rows: list[dict], free_rows: list[dict]) -> dict:
    """rows: object executions with 'truth', 'found', 'slid_mm'; free_rows: object-free with 'found'."""
    slid = [r for r in rows if r["truth"] is not None and r["slid_mm"] >= SLID_MM]
    found = [r for r in slid if r["found"] is not None]
    errors = [abs(r["found"] - r["truth"]) * 1e3 for r in found]
    return {
        "object_executions": len(rows),
        "slid_at_least_0.5_mm_before_peak_speed": len(slid),
        "recall": round(len(found) / len(slid), 3) if slid else None,
        "onset_error_ms": stats(errors),
        "heard_without_a_slip_before_peak_speed": sum(r["truth"] is None and r["found"] is not None for r in rows),
        "false_alarms": sum(r["found"] is not None for r in free_rows),
        "object_free_executions": len(free_rows),
    }


def offline(grid, out: Path, records: list[dict], audio_topic: str) -> dict:
    from tray_transport.data.collection import load_recorded_trial
    from tray_transport.hearing.onset import OnsetDetector

    results = {"profile": ([], []), "stationary": ([], [])}
    for a_lim, j_lim in grid.settings():
        for direction in ("out", "back"):
            mine = [
                r
                for r in records
                if (r["acceleration_limit"], r["jerk_limit"], r["direction"]) == (a_lim, j_lim, direction)
            ]
            trials = {r["id"]: load_recorded_trial(out / r["bag"], audio_topic) for r in mine}
            calibration = [r for r in mine if r["purpose"] == "calibration"]
            checks = [r for r in mine if r["purpose"] == "check"]
            held_out, free_eval = checks[: len(checks) // 2], checks[len(checks) // 2 :]
            profile = grid.profile(next(e for e in grid.executions() if e.id == mine[0]["id"]))
            until = float(profile.times[np.argmax(profile.speed())])
            bins = np.arange(0.0, profile.duration, 0.002)
            fs = trials[mine[0]["id"]].sample_rate
            for method, (rows, free_rows) in results.items():
                detector = OnsetDetector.calibrate(
                    method,
                    [(trials[r["id"]].audio, trials[r["id"]].audio_start) for r in calibration],
                    [(trials[r["id"]].audio, trials[r["id"]].audio_start) for r in held_out],
                    fs,
                    bins,
                    until,
                )
                for r in mine:
                    if r["purpose"] == "object":
                        t = trials[r["id"]]
                        rows.append(
                            {
                                "truth": first_before(r["truth_onsets_s"], until),
                                "slid_mm": max(r["displacement_mm"]),
                                "found": detector.onset(t.audio, t.audio_start, until),
                            }
                        )
                for r in free_eval:
                    t = trials[r["id"]]
                    free_rows.append({"found": detector.onset(t.audio, t.audio_start, until)})
    return {method: onset_metrics(*pair) for method, pair in results.items()}


def first_before(onsets, until):
    return next((t for t in onsets if t <= until), None)


def core_real_time_factor(grid, out: Path, records: list[dict], audio_topic: str) -> dict:
    """StreamingOnset alone, fed 1024-frame chunks of recorded object trials, pinned to one core."""
    from tray_transport.data.collection import load_recorded_trial
    from tray_transport.hearing.onset import NoiseProfile, OnsetDetector, StreamingOnset
    from tray_transport.hearing.spectrogram import binned_spectrogram

    os.sched_setaffinity(0, {0})
    a_lim, j_lim = grid.settings()[-1]
    mine = [r for r in records if (r["acceleration_limit"], r["jerk_limit"], r["direction"]) == (a_lim, j_lim, "out")]
    trials = {r["id"]: load_recorded_trial(out / r["bag"], audio_topic) for r in mine}
    profile = grid.profile(next(e for e in grid.executions() if e.id == mine[0]["id"]))
    bins = np.arange(0.0, profile.duration, 0.002)
    fs = 44100
    noise = [
        binned_spectrogram(trials[r["id"]].audio, fs, trials[r["id"]].audio_start, bins)
        for r in mine
        if r["purpose"] == "calibration"
    ]
    detector = OnsetDetector("profile", bins, fs, NoiseProfile.from_spectrograms(noise), threshold=1e9)  # never fires
    audio_s = compute_s = 0.0
    for r in mine:
        t = trials[r["id"]]
        stream = StreamingOnset(detector, int(round(-t.audio_start * fs)), until=profile.duration)
        start = time.process_time()
        for i in range(0, len(t.audio), 1024):
            stream.feed(i, t.audio[i : i + 1024])
        compute_s += time.process_time() - start
        audio_s += len(t.audio) / fs
    return {
        "audio_s": round(audio_s, 2),
        "cpu_s": round(compute_s, 4),
        "real_time_factor": round(audio_s / compute_s, 1),
    }


def main() -> dict:
    from tray_transport.data.collection import CollectionGrid
    from tray_transport.resources import CONFIG_DIR, DEFAULT_COLLECTION_GRID

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="config/collection_quick.yaml's grid")
    parser.add_argument("--checks", type=int, default=4, help="object-free checks per setting and direction")
    parser.add_argument("--out", help="collection folder (default: a temporary one)")
    args = parser.parse_args()
    out = Path(args.out or tempfile.mkdtemp(prefix="bench_online_detector_"))
    out.mkdir(parents=True, exist_ok=True)
    raw = yaml.safe_load(
        ((CONFIG_DIR / "collection_quick.yaml") if args.quick else DEFAULT_COLLECTION_GRID).read_text()
    )
    raw["object_free_checks_per_direction"] = args.checks
    raw.pop("arcs", None)  # the paper's lines: the planner's arcs have no line profile to find the peak speed on
    grid_path = out / "bench_grid.yaml"
    grid_path.write_text(yaml.safe_dump(raw))
    grid = CollectionGrid.load(grid_path)

    started = time.monotonic()
    online = collect_online(grid_path, out)
    records = [json.loads(line) for line in (out / "manifest.jsonl").read_text().splitlines() if line.strip()]
    peak = {}
    for execution in grid.executions():
        profile = grid.profile(execution)
        peak[execution.id] = float(profile.times[np.argmax(profile.speed())])
    online_rows = [
        {
            "truth": first_before(r["truth_onsets_s"], peak[r["id"]]),
            "slid_mm": max(r["displacement_mm"]),
            "found": r["heard"][0]["onset_s"] if r["heard"] else None,
        }
        for r in records
        if r["purpose"] == "object"
    ]
    online_free = [
        {"found": r["heard"][0]["onset_s"] if r["heard"] else None} for r in records if r["purpose"] == "check"
    ]
    audio_processed_s = sum(grid.start_delay + r["duration_s"] + grid.settle_time for r in records)
    latencies = event_latencies_ms(online["chunks"], online["events"])
    report = {
        "benchmark": "slip onsets heard across the collection grid (simulated workcell) vs ground truth",
        "grid": {
            "a_lim_m_s2": grid.acceleration_limits,
            "j_lim_m_s3": grid.jerk_limits,
            "per_setting_and_direction": f"{grid.executions_per_direction} calibration, {args.checks} checks, "
            f"{grid.executions_per_direction} per object",
            "objects": [f"{o.name} ({o.material}, mu_s {o.mu_s})" for o in grid.objects],
        },
        "executions": len(records),
        "online": {
            **onset_metrics(online_rows, online_free),
            "detector_cpu_s": round(online["detector_cpu_s"], 2),
            "audio_processed_s": round(audio_processed_s, 1),
            "detector_process_real_time_factor": round(audio_processed_s / online["detector_cpu_s"], 1),
            "chunk_to_event_ms": stats(latencies),
        },
        "offline": offline(grid, out, records, online["audio_topic"]),
        "detector_core_one_core": core_real_time_factor(grid, out, records, online["audio_topic"]),
        "collection_wall_time_s": round(online["summary"]["wall_time_s"], 1),
        "wall_time_s": round(time.monotonic() - started, 1),
        "load_average_1min_at_end": round(os.getloadavg()[0], 2),
        "command": "python bench/bench_online_detector.py"
        + (" --quick" if args.quick else "")
        + f" --checks {args.checks}",
        "date": time.strftime("%Y-%m-%d"),
    }
    RESULTS.mkdir(exist_ok=True)
    name = "online_detector_quick.json" if args.quick else "online_detector.json"
    (RESULTS / name).write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps({k: report[k] for k in ("online", "offline", "detector_core_one_core", "wall_time_s")}, indent=2))
    return report


if __name__ == "__main__":
    main()
