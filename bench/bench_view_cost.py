"""Benchmark: what `tray-transport view` costs a running cell — the mock driver's CPU and its
/joint_states rate without the view and with it (a headless Chromium on the page), and the view's
own CPU, in the same run.

One mock_ur5e_driver_node (real time, simulated workcell: 500 Hz joint states, the microphone's
audio, the truth and markers at 50 Hz) on loopback DDS in a domain of its own. Phase 1: the driver
alone for --seconds. Phase 2: with the view (`tray-transport view`, on the microphone's topic), no
browser. Phase 3: and a headless Chromium showing the page on this machine (software WebGL: a user's
browser runs elsewhere, on a GPU; here it shares the cell's two cores). The browser's CPU is its main
process's alone (its renderer and GPU processes are children). CPU seconds per second from
/proc (utime + stime of each process, children excluded); the joint-state rate as this process's own
subscription receives it, the same way in both phases.

Run:  .venv/bin/python bench/bench_view_cost.py [--seconds 20]
Writes bench/results/view_cost.json with the command and the machine's load.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
PORT = 8792


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def wait_for(process: subprocess.Popen, log: Path, text: str, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while text not in log.read_text(errors="replace"):
        if process.poll() is not None or time.monotonic() > deadline:
            raise RuntimeError(f"no '{text}' from {process.args}: {log.read_text()[-2000:]}")
        time.sleep(0.1)


def measure(seconds: float, pids: dict[str, int], counter) -> dict:
    start = {name: cpu_seconds(pid) for name, pid in pids.items()}
    count0, wall0 = counter(), time.monotonic()
    time.sleep(seconds)
    wall = time.monotonic() - wall0
    result = {f"{name}_cpu_per_s": round((cpu_seconds(pid) - start[name]) / wall, 4) for name, pid in pids.items()}
    result["joint_states_hz_received_here"] = round((counter() - count0) / wall, 1)
    result["load_average"] = os.getloadavg()
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0)
    args = parser.parse_args()
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from tray_transport.ros.environment import isolated_ros_environment

    isolated_ros_environment()
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from tray_transport.ros.driver_client import spin_in_background
    from tray_transport.ros.processes import module_command, node_environment

    scratch = Path(tempfile.mkdtemp())
    started = []

    def start(name: str, command: list[str]) -> subprocess.Popen:
        log = scratch / f"{name}.log"
        process = subprocess.Popen(command, stdout=log.open("w"), stderr=subprocess.STDOUT, env=node_environment())
        started.append(process)
        return process

    try:
        driver = start("driver", module_command("tray_transport.ros.mock_ur5e_driver_node"))
        wait_for(driver, scratch / "driver.log", "simulated workcell on")
        rclpy.init()
        node = rclpy.create_node("bench_view_cost")
        received = [0]
        node.create_subscription(
            JointState,
            "/joint_states",
            lambda _: received.__setitem__(0, received[0] + 1),
            QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE),
        )
        spin_in_background(node)
        time.sleep(3.0)
        alone = measure(args.seconds, {"driver": driver.pid}, lambda: received[0])
        view = start(
            "view",
            module_command("tray_transport.apps.cli", "view", "--port", str(PORT), "--audio-topic", "mock/contact_mic"),
        )
        wait_for(view, scratch / "view.log", "view up")
        time.sleep(3.0)
        with_view = measure(args.seconds, {"driver": driver.pid, "view": view.pid}, lambda: received[0])
        browser = start(
            "chromium",
            [
                shutil.which("chromium") or "chromium",
                "--headless=new",
                "--no-sandbox",
                "--use-angle=swiftshader",
                "--enable-unsafe-swiftshader",
                f"--virtual-time-budget={int((args.seconds + 10) * 1000)}",
                "--dump-dom",
                f"http://127.0.0.1:{PORT}",
            ],
        )
        time.sleep(5.0)  # the page loads and connects
        with_browser = measure(
            args.seconds, {"driver": driver.pid, "view": view.pid, "browser": browser.pid}, lambda: received[0]
        )
        browser.wait(timeout=120)
    finally:
        for process in reversed(started):
            if process.poll() is None:
                process.send_signal(2)
                try:
                    process.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    process.kill()
    result = {
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "seconds_per_phase": args.seconds,
        "driver_alone": alone,
        "driver_with_the_view": with_view,
        "driver_with_the_view_and_a_browser_here": with_browser,
        "driver_cpu_ratio_with_the_view": round(with_view["driver_cpu_per_s"] / alone["driver_cpu_per_s"], 3),
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform()},
    }
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "view_cost.json").write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))
    os._exit(0)


if __name__ == "__main__":
    main()
