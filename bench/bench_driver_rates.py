"""Benchmark: the mock driver's /joint_states rate and jitter at real time, and its fast mode's
speed-up against the wall clock — what the tests do not assert, since both depend on the machine.

One mock_ur5e_driver_node process (config/mock_ur5e_driver.yaml, the simulated workcell on,
loopback DDS, a domain of its own via tray_transport.ros.environment) and this process's rclpy node
subscribing to /joint_states as the tests' DriverClient does (reliable, depth 1000, drained) and
to /clock:

- real time (fast_mode false, 500 Hz): from the states' stamps, the rate over the whole window
  and over each 1 s window (the tests once asserted 500 Hz +- 2 % over 1 s) and the stamp
  interval's deviation from 2 ms (the driver's timer jitter); from the arrival times here, the
  arrival interval and the delay stamp -> arrival (both on the wall clock);
- fast mode (fast_mode true) at each --steps value of fast_mode_steps_per_tick (controller
  periods per 2 ms tick of wall time; the nominal speed-up): the simulated time's advance over
  the wall time (whole window and 1 s windows), the ticks per wall second (nominal 500), and
  whether every state published (one per period of simulated time) was received here
  (states_missing, and where the gaps were).

Each phase starts a fresh driver, waits --warm-up s, then records --seconds s; the driver's CPU
time over the window is read from /proc. The machine's load average is recorded at every phase
(others share the cores), and --burners N adds N CPU-bound processes of this benchmark's own
for a loaded-machine figure.

Run:  .venv/bin/python bench/bench_driver_rates.py [--seconds 15] [--steps 1 10 100] [--burners 0]
          [--driver-param NAME:=VALUE ...]
Writes bench/results/driver_rates.json (--burners N: driver_rates_burners<N>.json; or --output).
What TF and the truth with its markers cost the driver: the same phases with --driver-param
tf_publish_rate:=0.1 (TF as good as off), and with truth_rate:=0.1 too (bench/README).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import platform
import shlex
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from tray_transport.ros.environment import isolated_ros_environment

RESULTS_DIR = Path(__file__).resolve().parent / "results"
REPO = Path(__file__).resolve().parent.parent
DRIVER_CONFIG = REPO / "config" / "mock_ur5e_driver.yaml"
PERIOD_NS = 2_000_000  # 500 Hz
TEST_RATE_TOLERANCE = 0.02  # the +- 2 % the tests once asserted over 1 s windows


def machine_load() -> dict:
    uptime = subprocess.run(["uptime"], check=False, capture_output=True, text=True).stdout.strip()
    return {"loadavg_1_5_15": [round(x, 2) for x in os.getloadavg()], "uptime": uptime}


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def burn(stop) -> None:
    while not stop.is_set():
        sum(i * i for i in range(10_000))


def stats(values, unit_scale: float = 1.0, digits: int = 3) -> dict:
    values = np.asarray(values, dtype=float) * unit_scale
    if not len(values):
        return {"n": 0}
    return {
        "n": int(len(values)),
        **{
            k: round(float(v), digits)
            for k, v in (
                ("mean", values.mean()),
                ("std", values.std()),
                ("min", values.min()),
                ("p1", np.percentile(values, 1)),
                ("median", np.median(values)),
                ("p95", np.percentile(values, 95)),
                ("p99", np.percentile(values, 99)),
                ("max", values.max()),
            )
        },
    }


def per_window(times_ns: np.ndarray, values: np.ndarray, window_ns: int = 1_000_000_000) -> np.ndarray:
    """How much `values` (interpolated in times_ns) advances over each whole window of times_ns."""
    edges = np.arange(times_ns[0], times_ns[-1] - window_ns + 1, window_ns)
    at = np.interp(np.concatenate([edges, edges[-1:] + window_ns]), times_ns, values)
    return np.diff(at)


class Recorder:
    """(header stamp, arrival wall time) of each /joint_states; (value, arrival) of each /clock."""

    def __init__(self, node):
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState

        self.states: list[tuple[int, int]] = []
        self.clock: list[tuple[int, int]] = []
        self.recording = False
        from tray_transport.ros.draining import create_draining_subscription

        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)  # as DriverClient's
        create_draining_subscription(node, JointState, "/joint_states", self._on_state, qos)
        node.create_subscription(Clock, "/clock", self._on_clock, qos)

    def _on_state(self, msg) -> None:
        if self.recording:
            self.states.append((msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec, time.time_ns()))

    def _on_clock(self, msg) -> None:
        if self.recording:
            self.clock.append((msg.clock.sec * 1_000_000_000 + msg.clock.nanosec, time.time_ns()))


def run_phase(
    recorder: Recorder, fast: bool, steps: int, seconds: float, warm_up: float, overrides: list[str] = ()
) -> dict:
    recorder.states, recorder.clock = [], []
    log_path = Path(tempfile.mkstemp(prefix="driver_rates_", suffix=".log")[1])
    command = [
        sys.executable,
        "-m",
        "tray_transport.ros.mock_ur5e_driver_node",
        "--ros-args",
        "--params-file",
        str(DRIVER_CONFIG),
        "-p",
        f"fast_mode:={str(fast).lower()}",
        "-p",
        f"fast_mode_steps_per_tick:={steps}",
        *(arg for override in overrides for arg in ("-p", override)),
    ]
    with log_path.open("w") as log:
        driver = subprocess.Popen(
            command, stdout=log, stderr=subprocess.STDOUT, env=dict(os.environ, PYTHONUNBUFFERED="1")
        )
    try:
        deadline = time.monotonic() + 60
        while "driver up" not in log_path.read_text():
            if driver.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError("the mock driver did not come up:\n" + log_path.read_text())
            time.sleep(0.1)
        time.sleep(warm_up)
        load = machine_load()
        cpu0, wall0 = cpu_seconds(driver.pid), time.monotonic()
        recorder.recording = True
        time.sleep(seconds)
        recorder.recording = False
        driver_cpu, wall = cpu_seconds(driver.pid) - cpu0, time.monotonic() - wall0
    finally:
        driver.send_signal(signal.SIGINT)
        try:
            driver.wait(timeout=20)
        except subprocess.TimeoutExpired:
            driver.kill()
            driver.wait()
    log_path.unlink()

    states = np.array(recorder.states, dtype=np.int64).reshape(-1, 2)
    stamps, arrivals = states[:, 0], states[:, 1]
    phase = {
        "fast_mode": fast,
        "fast_mode_steps_per_tick": steps if fast else None,
        "recorded_wall_s": round(wall, 2),
        "load_at_start": load,
        "driver_cpu_s": round(driver_cpu, 2),
        "driver_cpu_share_of_one_core": round(driver_cpu / wall, 3),
        "states_received": int(len(stamps)),
    }
    if not len(stamps) > 2:
        return {**phase, "problem": "fewer than 3 joint states received"}
    simulated_span_periods = (stamps[-1] - stamps[0]) // PERIOD_NS
    phase["states_received_per_period_of_stamps"] = round(float((len(stamps) - 1) / simulated_span_periods), 5)
    if fast:  # one state per period of simulated time was published: what did not arrive here
        gaps = np.nonzero(np.diff(stamps) != PERIOD_NS)[0]
        phase["states_missing"] = int(simulated_span_periods + 1 - len(stamps))
        phase["gaps_first_20"] = [
            {
                "after_wall_s": round(float((arrivals[i] - arrivals[0]) * 1e-9), 2),
                "periods": int((stamps[i + 1] - stamps[i]) // PERIOD_NS),
            }
            for i in gaps[:20]
        ]
    if not fast:
        rate_1s = per_window(stamps, np.arange(len(stamps), dtype=float))  # states per 1 s of stamps
        phase.update(
            {
                "rate_hz": round(float((len(stamps) - 1) / ((stamps[-1] - stamps[0]) * 1e-9)), 2),
                "rate_hz_per_1s_window": stats(rate_1s, digits=1),
                "1s_windows_outside_500_hz_2_percent": int(np.sum(np.abs(rate_1s / 500.0 - 1) > TEST_RATE_TOLERANCE)),
                "stamp_interval_ms": stats(np.diff(stamps), 1e-6, 4),
                "stamp_interval_jitter_ms": stats(np.abs(np.diff(stamps) - PERIOD_NS), 1e-6, 4),
                "stamp_intervals_over_1.5_periods": int(np.sum(np.diff(stamps) > 1.5 * PERIOD_NS)),
                "arrival_interval_ms": stats(np.diff(arrivals), 1e-6, 4),
                "delay_stamp_to_arrival_ms": stats(arrivals - stamps, 1e-6, 3),
            }
        )
    else:
        clock = np.array(recorder.clock, dtype=np.int64).reshape(-1, 2)
        values, clock_arrivals = clock[:, 0], clock[:, 1]
        factor_1s = per_window(clock_arrivals, values.astype(float)) / 1e9  # simulated s per 1 s of wall time
        phase.update(
            {
                "speed_up_vs_wall": round(
                    float((values[-1] - values[0]) / (clock_arrivals[-1] - clock_arrivals[0])), 3
                ),
                "speed_up_nominal": steps,
                "speed_up_per_1s_window": stats(factor_1s, digits=3),
                "ticks_per_wall_s": round(
                    float((len(values) - 1) / ((clock_arrivals[-1] - clock_arrivals[0]) * 1e-9)), 1
                ),
                "ticks_per_wall_s_nominal": 500,
                "clock_steps_not_one_tick": int(np.sum(np.diff(values) != steps * PERIOD_NS)),
            }
        )
    return phase


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=15.0, help="recorded wall time per phase, s")
    parser.add_argument("--warm-up", type=float, default=3.0, help="wall time after the driver is up, s")
    parser.add_argument(
        "--steps", type=int, nargs="+", default=[1, 10, 100], help="fast_mode_steps_per_tick values to measure (1-100)"
    )
    parser.add_argument("--burners", type=int, default=0, help="CPU-bound processes run meanwhile")
    parser.add_argument("--output", type=Path, help="results file (default: bench/results/driver_rates*.json)")
    parser.add_argument(
        "--driver-param",
        action="append",
        default=[],
        metavar="NAME:=VALUE",
        help="a driver parameter for every phase (e.g. tf_publish_rate:=0.1: TF as good as off); repeatable",
    )
    args = parser.parse_args()
    ros = isolated_ros_environment()  # loopback DDS and a domain of our own, inherited by the driver

    import rclpy

    from tray_transport.ros.driver_client import spin_in_background

    git_head = subprocess.run(
        ["git", "-C", str(REPO), "describe", "--always", "--dirty"], check=False, capture_output=True, text=True
    ).stdout.strip()
    stop = multiprocessing.Event()
    burners = [multiprocessing.Process(target=burn, args=(stop,), daemon=True) for _ in range(args.burners)]
    for burner in burners:
        burner.start()
    load_at_start = machine_load()
    rclpy.init()
    node = rclpy.create_node("bench_driver_rates")
    recorder = Recorder(node)
    executor, _ = spin_in_background(node)
    phases = []
    try:
        for fast, steps in [(False, 10)] + [(True, s) for s in args.steps]:
            print(f"{'fast mode, ' + str(steps) + ' steps per tick' if fast else 'real time'} ...", flush=True)
            phases.append(run_phase(recorder, fast, steps, args.seconds, args.warm_up, args.driver_param))
            print(json.dumps(phases[-1]), flush=True)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
        stop.set()
        for burner in burners:
            burner.join(timeout=5)

    real_time = phases[0]
    report = {
        "benchmark": "mock driver: /joint_states rate and jitter at real time; fast mode's speed-up vs the wall clock",
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "command": shlex.join(["python", "bench/bench_driver_rates.py", *sys.argv[1:]]),
        "machine": {"python": sys.version.split()[0], "platform": platform.platform(), "cpus": os.cpu_count()},
        "git_head": git_head,
        "ros": ros,
        "burners": args.burners,
        "driver_parameters": args.driver_param,
        "summary": {
            "real_time_rate_hz": real_time.get("rate_hz"),
            "real_time_rate_hz_1s_windows_min_max": [
                real_time.get("rate_hz_per_1s_window", {}).get(k) for k in ("min", "max")
            ],
            "real_time_stamp_jitter_ms_p99": real_time.get("stamp_interval_jitter_ms", {}).get("p99"),
            "fast_mode_speed_up_vs_wall": {
                str(p["fast_mode_steps_per_tick"]): p.get("speed_up_vs_wall") for p in phases[1:]
            },
            "fast_mode_states_missing": {
                str(p["fast_mode_steps_per_tick"]): p.get("states_missing") for p in phases[1:]
            },
        },
        "phases": phases,
        "machine_load": {"start": load_at_start, "end": machine_load()},
    }
    name = "driver_rates.json" if not args.burners else f"driver_rates_burners{args.burners}.json"
    output = args.output or RESULTS_DIR / name
    output.parent.mkdir(parents=True, exist_ok=True)
    output.write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(report["summary"], indent=2))
    print(f"wrote {output}")
    return 0 if all("problem" not in p for p in phases) else 1


if __name__ == "__main__":
    sys.exit(main())
