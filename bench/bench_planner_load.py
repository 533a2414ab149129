"""Benchmark: planner_node under load — sequential calls, then concurrent clients.

One planner_node process (config/planner.yaml, loopback DDS, a domain of its own via
tray_transport.ros.environment) serves /plan_transport to client processes, each with its own rclpy
node: first one client making 1,000 sequential calls, then 4 clients at once making 50 calls
each. The requests mix the paper's task (one cube, mu_s cycling over 0.17 / 0.21 / 0.30) with
an invalid request every 25th call (NaN goal, unknown frame, mu_s = 0, negative duration).

Checked on every answer: a valid request succeeds, with a non-negative friction margin at
500 Hz and a duration within 0.5 % of the core planner's own plan of the same request,
computed here beforehand without ROS; an invalid one fails with its reason in the message.
How many durations equal the reference to 1e-6 s is counted beside it: not all do, because
ProxSuite (its AVX-512 build) returns a different last bit for the same QP in about one solve
in four, and at mu_s 0.30 the SQP then ends on one of two feasible durations 0.1 % apart.
Recorded: client-side latency (median, p95, max, histogram), the
planner's own planning_time, planner RSS (VmRSS, VmHWM from /proc/<pid>/status) before, between
and after the phases, its CPU time, and the machine's load average (others share the cores).

Run:  .venv/bin/python bench/bench_planner_load.py [--quick]
Writes bench/results/planner_load.json (--quick: planner_load_quick.json, 30 + 4 x 5 calls).
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import os
import platform
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

for variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(variable, "1")  # the node inherits these: same numerics as the reference

import numpy as np  # noqa: E402 (after the thread variables)
import yaml  # noqa: E402 (after the thread variables)

from tray_transport.ros.environment import isolated_ros_environment  # noqa: E402 (after the thread variables)

RESULTS_DIR = Path(__file__).resolve().parent / "results"
REPO = Path(__file__).resolve().parent.parent
PLANNER_CONFIG = REPO / "config" / "planner.yaml"
START, GOAL = (0.75, 0.30, 0.20), (0.15, 0.80, 0.20)
MU_S_VALUES = (0.17, 0.21, 0.30)
INVALID_EVERY = 25  # every 25th call is an invalid request
DURATION_TOLERANCE = 0.005  # relative to the reference: a correct answer
IDENTICAL_TOLERANCE = 1e-6  # s: an answer equal to the reference
CALL_TIMEOUT = 120.0  # s, one answer (queueing behind other clients included)
# Invalid requests: what is changed, and what the answer's message must say.
INVALID = {
    "nan_goal": "position is not finite",
    "unknown_frame": "unknown goal frame 'world'",
    "zero_mu_s": "mu_s must be in (0, 2]",
    "negative_duration": "duration must be >= 0",
}


def schedule(count: int, offset: int = 0) -> list[tuple[str, object]]:
    """Requests as (kind, value): ('valid', mu_s) or ('invalid', INVALID key)."""
    invalid_kinds = list(INVALID)
    items = []
    for i in range(offset, offset + count):
        if i % INVALID_EVERY == INVALID_EVERY - 1:
            items.append(("invalid", invalid_kinds[(i // INVALID_EVERY) % len(invalid_kinds)]))
        else:
            items.append(("valid", MU_S_VALUES[i % len(MU_S_VALUES)]))
    return items


def request_msg(kind: str, value):
    """The PlanTransport request for a schedule item: the paper's task, or a broken copy of it."""
    from tray_transport_interfaces.msg import TransportObject
    from tray_transport_interfaces.srv import PlanTransport

    request = PlanTransport.Request()
    for stamped, (x, y, z) in ((request.start, START), (request.goal, GOAL)):
        stamped.header.frame_id = "base"
        stamped.pose.position.x, stamped.pose.position.y, stamped.pose.position.z = x, y, z
        stamped.pose.orientation.w = 1.0
    cube = TransportObject(name="cube", material="PLA", mass=0.05, mu_s=value if kind == "valid" else 0.21)
    cube.centroid.z = 0.025
    request.objects = [cube]
    request.friction_model = "coulomb"
    if kind == "invalid":
        if value == "nan_goal":
            request.goal.pose.position.x = math.nan
        elif value == "unknown_frame":
            request.goal.header.frame_id = "world"
        elif value == "zero_mu_s":
            request.objects[0].mu_s = 0.0
        elif value == "negative_duration":
            request.duration = -0.5
    return request


def reference_durations() -> dict[float, float]:
    """Duration (s) of the core planner's plan of each valid request, without ROS."""
    from tray_transport.model.description import PAPER_START_POSITIONS, RobotConfig
    from tray_transport.model.objects import TransportedObject
    from tray_transport.model.robot import TrayRobot, level_tray_pose
    from tray_transport.planning import PlannerSettings, TransportPlanner
    from tray_transport.planning.request import TransportRequest, build_problem
    from tray_transport.resources import DEFAULT_ROBOT_CONFIG

    parameters = yaml.safe_load(PLANNER_CONFIG.read_text())["/**"]["ros__parameters"]
    known = PlannerSettings.__dataclass_fields__
    settings = PlannerSettings(**{k: v for k, v in parameters.items() if k in known})
    robot = TrayRobot(RobotConfig.load(DEFAULT_ROBOT_CONFIG))
    planner = TransportPlanner(robot, settings)
    durations = {}
    for mu_s in MU_S_VALUES:
        request = TransportRequest(
            goal_pose=level_tray_pose(np.array(GOAL)),
            goal_frame="base",
            objects=[TransportedObject("cube", (0.0, 0.0, 0.025), mu_s)],
            friction_model="coulomb",
            duration=0.0,
            start_pose=level_tray_pose(np.array(START)),
        )
        result = planner.plan(build_problem(request, robot, None, np.array(PAPER_START_POSITIONS), {}, None))
        assert result.success, result.message
        durations[mu_s] = result.duration
    return durations


def run_client(name: str, items: list, results) -> None:
    """A client process: its own rclpy node calls /plan_transport for each item in turn."""
    import rclpy
    from tray_transport_interfaces.srv import PlanTransport

    rclpy.init()
    node = rclpy.create_node(f"load_client_{name}")
    client = node.create_client(PlanTransport, "/plan_transport")
    records = []
    try:
        if not client.wait_for_service(timeout_sec=30.0):
            raise RuntimeError("/plan_transport not found")
        for index, (kind, value) in enumerate(items):
            request = request_msg(kind, value)
            sent = time.perf_counter()
            future = client.call_async(request)
            rclpy.spin_until_future_complete(node, future, timeout_sec=CALL_TIMEOUT)
            latency = time.perf_counter() - sent
            response = future.result()
            records.append(
                {
                    "client": name,
                    "index": index,
                    "kind": kind,
                    "value": value,
                    "latency_s": latency,
                    "answered": response is not None,
                    "success": bool(response.success) if response else None,
                    "duration_s": response.duration if response else None,
                    "planning_time_s": response.planning_time if response else None,
                    "min_friction_margin": response.min_friction_margin if response else None,
                    "message": response.message if response else f"no answer within {CALL_TIMEOUT:.0f} s",
                }
            )
    finally:
        results.put((name, records))
        node.destroy_node()
        rclpy.try_shutdown()


def run_clients(specs: dict[str, list]) -> list[dict]:
    """Run one client process per spec at once; all their records, or an error if one died."""
    context = multiprocessing.get_context("spawn")
    results = context.Queue()
    processes = [context.Process(target=run_client, args=(name, items, results)) for name, items in specs.items()]
    for process in processes:
        process.start()
    collected = dict(results.get() for _ in processes)
    for process in processes:
        process.join()
    return [record for name in specs for record in collected[name]]


def proc_status(pid: int) -> dict[str, float]:
    """VmRSS and VmHWM of a process, MiB."""
    values = {}
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        key, _, rest = line.partition(":")
        if key in ("VmRSS", "VmHWM"):
            values[key] = int(rest.split()[0]) / 1024.0
    return values


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def machine_load() -> dict:
    """Load average and `uptime` (others share this machine's cores)."""
    uptime = subprocess.run(["uptime"], check=False, capture_output=True, text=True).stdout.strip()
    return {"loadavg_1_5_15": [round(x, 2) for x in os.getloadavg()], "uptime": uptime}


def check(records: list[dict], reference: dict[float, float]) -> list[str]:
    """What is wrong with the answers (empty when every one is right)."""
    problems = []
    for r in records:
        where = f"{r['client']}#{r['index']} ({r['kind']} {r['value']})"
        if not r["answered"]:
            problems.append(f"{where}: {r['message']}")
        elif r["kind"] == "valid":
            if not r["success"]:
                problems.append(f"{where}: failed: {r['message']}")
            elif abs(r["duration_s"] - reference[r["value"]]) > DURATION_TOLERANCE * reference[r["value"]]:
                problems.append(f"{where}: duration {r['duration_s']!r} s, reference {reference[r['value']]!r} s")
            elif r["min_friction_margin"] < 0.0:
                problems.append(f"{where}: friction margin {r['min_friction_margin']}")
        elif r["success"] or INVALID[r["value"]] not in r["message"]:
            problems.append(
                f"{where}: expected failure with '{INVALID[r['value']]}', got {r['success']} '{r['message']}'"
            )
    return problems


def durations_seen(records: list[dict], reference: dict[float, float]) -> dict:
    """Per mu_s: the distinct durations answered (s, with counts) and how many equal the reference."""
    seen = {}
    for mu_s, expected in reference.items():
        durations = [
            r["duration_s"] for r in records if r["kind"] == "valid" and r["value"] == mu_s and r.get("success")
        ]
        values, counts = np.unique(np.round(durations, 6), return_counts=True)
        seen[str(mu_s)] = {
            "answers": len(durations),
            "equal_to_reference": int(sum(abs(d - expected) <= IDENTICAL_TOLERANCE for d in durations)),
            "distinct_durations_s": {f"{v:.6f}": int(c) for v, c in zip(values, counts)},
        }
    return seen


def latency_stats(records: list[dict]) -> dict:
    latency = np.array([r["latency_s"] for r in records])
    valid = np.array([r["latency_s"] for r in records if r["kind"] == "valid"])
    invalid = np.array([r["latency_s"] for r in records if r["kind"] == "invalid"])
    planning = np.array([r["planning_time_s"] for r in records if r["kind"] == "valid" and r["success"]])
    edges = np.arange(0.0, math.ceil(latency.max() / 0.1) * 0.1 + 0.1, 0.1)
    counts, _ = np.histogram(latency, bins=edges)

    def summary(values: np.ndarray) -> dict:
        if not len(values):
            return {}
        return {
            k: round(float(v), 4)
            for k, v in (
                ("median_s", np.median(values)),
                ("p95_s", np.percentile(values, 95)),
                ("max_s", values.max()),
                ("min_s", values.min()),
                ("mean_s", values.mean()),
            )
        }

    return {
        "calls": len(records),
        "valid": len(valid),
        "invalid": len(invalid),
        "latency_all": summary(latency),
        "latency_valid": summary(valid),
        "latency_invalid": summary(invalid),
        "planning_time_valid": summary(planning),
        "histogram_0.1s_bins": {f"{lo:.1f}-{lo + 0.1:.1f}": int(c) for lo, c in zip(edges[:-1], counts) if c},
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="30 sequential + 4 x 5 concurrent calls")
    args = parser.parse_args()
    sequential_calls, clients, calls_per_client = (30, 4, 5) if args.quick else (1000, 4, 50)
    ros = isolated_ros_environment()  # loopback DDS and a domain of our own, inherited by every child

    load_at_start = machine_load()
    git_head = subprocess.run(
        ["git", "-C", str(REPO), "describe", "--always", "--dirty"], check=False, capture_output=True, text=True
    ).stdout.strip()
    print("reference plans (core planner, no ROS) ...", flush=True)
    reference = reference_durations()
    print("reference durations:", reference, flush=True)

    log_path = Path(tempfile.mkstemp(prefix="planner_load_", suffix=".log")[1])
    log = log_path.open("w")
    planner = subprocess.Popen(
        [sys.executable, "-m", "tray_transport.ros.planner_node", "--ros-args", "--params-file", str(PLANNER_CONFIG)],
        stdout=log,
        stderr=subprocess.STDOUT,
        env=dict(os.environ, PYTHONUNBUFFERED="1"),
    )
    rss_trace: list[tuple[float, float]] = []
    stop_sampling = threading.Event()

    def sample_rss() -> None:
        t0 = time.monotonic()
        while not stop_sampling.wait(1.0) and planner.poll() is None:
            rss_trace.append((round(time.monotonic() - t0, 1), round(proc_status(planner.pid)["VmRSS"], 1)))

    try:
        deadline = time.monotonic() + 60
        while "serving /plan_transport" not in log_path.read_text():
            if planner.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError("planner_node did not come up:\n" + log_path.read_text())
            time.sleep(0.1)
        memory = {"after_start": proc_status(planner.pid)}
        threading.Thread(target=sample_rss, daemon=True).start()

        print(f"sequential: {sequential_calls} calls ...", flush=True)
        started, cpu0 = time.perf_counter(), cpu_seconds(planner.pid)
        sequential = run_clients({"sequential": schedule(sequential_calls)})
        sequential_wall, sequential_cpu = time.perf_counter() - started, cpu_seconds(planner.pid) - cpu0
        memory["after_sequential"] = proc_status(planner.pid)
        load_after_sequential = machine_load()

        print(f"concurrent: {clients} x {calls_per_client} calls ...", flush=True)
        # Staggered so that every client meets an invalid request, at a different position
        specs = {f"c{k}": schedule(calls_per_client, offset=INVALID_EVERY - 1 - k) for k in range(clients)}
        started, cpu0 = time.perf_counter(), cpu_seconds(planner.pid)
        concurrent = run_clients(specs)
        concurrent_wall, concurrent_cpu = time.perf_counter() - started, cpu_seconds(planner.pid) - cpu0
        memory["after_concurrent"] = proc_status(planner.pid)
        alive = planner.poll() is None
    finally:
        stop_sampling.set()
        if planner.poll() is None:
            planner.send_signal(signal.SIGINT)
            try:
                planner.wait(timeout=20)
            except subprocess.TimeoutExpired:
                planner.kill()
                planner.wait()
        log.close()

    problems = {"sequential": check(sequential, reference), "concurrent": check(concurrent, reference)}
    report = {
        "benchmark": "planner_node under load: sequential, then concurrent /plan_transport clients",
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "command": "python bench/bench_planner_load.py" + (" --quick" if args.quick else ""),
        "machine": {"python": sys.version.split()[0], "platform": platform.platform(), "cpus": os.cpu_count()},
        "git_head": git_head,
        "ros": ros,
        "request": "paper's task, one cube at the tray centre, coulomb, mu_s cycling 0.17/0.21/0.30; "
        f"every {INVALID_EVERY}th call invalid ({', '.join(INVALID)})",
        "reference_durations_s": {str(k): v for k, v in reference.items()},
        "duration_tolerance_relative": DURATION_TOLERANCE,
        "sequential": {
            "calls": sequential_calls,
            "wall_s": round(sequential_wall, 1),
            "planner_cpu_s": round(sequential_cpu, 1),
            **latency_stats(sequential),
            "wrong_answers": len(problems["sequential"]),
            "durations": durations_seen(sequential, reference),
        },
        "concurrent": {
            "clients": clients,
            "calls_per_client": calls_per_client,
            "wall_s": round(concurrent_wall, 1),
            "planner_cpu_s": round(concurrent_cpu, 1),
            **latency_stats(concurrent),
            "wrong_answers": len(problems["concurrent"]),
            "durations": durations_seen(concurrent, reference),
        },
        "planner_memory_mib": {phase: {k: round(v, 1) for k, v in m.items()} for phase, m in memory.items()},
        "planner_rss_trace_s_mib": rss_trace[:: max(1, len(rss_trace) // 60)],
        "planner_alive_after_load": alive,
        "planner_exit_code": planner.returncode,
        "machine_load": {"start": load_at_start, "after_sequential": load_after_sequential, "end": machine_load()},
        "problems": problems["sequential"][:20] + problems["concurrent"][:20],
    }
    output = RESULTS_DIR / ("planner_load_quick.json" if args.quick else "planner_load.json")
    output.parent.mkdir(parents=True, exist_ok=True)
    output.write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps({k: report[k] for k in ("sequential", "concurrent", "planner_memory_mib", "problems")}, indent=2))
    print(f"wrote {output}; planner log {log_path}")
    return 0 if alive and not any(problems.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
