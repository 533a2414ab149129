"""Benchmark: the demo's wall time without `tray-transport view` and with it, in the same sitting.

`tray-transport demo --quick` (the CI variant: every phase of the main job, fewer configurations)
runs --runs times in each of --modes, in turn: `alone`; `view`, with `tray-transport view` on the
demo's DDS domain (read off the demo's first line) from as soon as the demo names it; and
`view_and_browser`, with a headless Chromium keeping the page open on this machine for the whole
run too (relaunched should it exit): a person watching with their browser on the cell's two cores,
rendering WebGL in software, the worst case (a user's browser runs elsewhere, on a GPU). Reported
per run: the demo's wall time and its phases' (from its results.json), the view's and the
browser's CPU seconds, and the load average before and after; then each mode's mean wall time
over the alone one's.

Run:  .venv/bin/python bench/bench_view_on_demo.py [--runs 1]
Writes bench/results/view_on_demo.json with the command and the machine context.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
REPO = Path(__file__).resolve().parents[1]
PORT = 8793


def reaped_cpu_seconds(process: subprocess.Popen, block: bool) -> float | None:
    """The CPU seconds (user + system, its waited-for children included: Chromium's renderer and GPU
    processes) of `process` once it has exited, reaping it; None while it runs (block=False)."""
    pid, status, usage = os.wait4(process.pid, 0 if block else os.WNOHANG)
    if pid == 0:
        return None
    process.returncode = os.waitstatus_to_exitcode(status)
    return usage.ru_utime + usage.ru_stime


def stop(process: subprocess.Popen) -> float:
    """SIGINT, then (after 30 s) SIGKILL; its CPU seconds."""
    process.send_signal(2)
    deadline = time.monotonic() + 30.0
    while (cpu := reaped_cpu_seconds(process, block=False)) is None:
        if time.monotonic() > deadline:
            process.kill()
            return reaped_cpu_seconds(process, block=True)
        time.sleep(0.1)
    return cpu


def browser_command(profile: Path) -> list[str]:
    """A headless Chromium that keeps the page open until stopped (a debugging port keeps it alive;
    --dump-dom would end it once its virtual time ran out, and a relaunch costs more than a page)."""
    return [
        shutil.which("chromium") or "chromium",
        "--headless=new",
        "--no-sandbox",
        "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader",
        "--remote-debugging-port=0",
        f"--user-data-dir={profile}",
        f"http://127.0.0.1:{PORT}",
    ]


MODES = ("alone", "view", "view_and_browser")


def run_demo(mode: str, scratch: Path) -> dict:
    """One `demo --quick` alone, with the view, or with the view and a browser on it; its wall time and costs."""
    with_view, with_browser = mode != "alone", mode == "view_and_browser"
    out = scratch / f"demo_{mode}_{time.monotonic_ns()}"
    load_before = os.getloadavg()
    started = time.monotonic()
    demo = subprocess.Popen(
        [sys.executable, "-m", "tray_transport.apps.cli", "demo", "--quick", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        cwd=REPO,
    )
    view = browser = None
    view_cpu = browser_cpu = 0.0
    launches = 0
    try:
        for line in demo.stdout:
            domain = re.search(r"DDS on loopback, domain (\d+)", line)
            if domain and with_view:
                env = dict(os.environ, ROS_DOMAIN_ID=domain.group(1))
                view = subprocess.Popen(
                    [sys.executable, "-m", "tray_transport.apps.cli", "view", "--port", str(PORT)],
                    stdout=(scratch / "view.log").open("w"),
                    stderr=subprocess.STDOUT,
                    env=env,
                    cwd=REPO,
                )
                time.sleep(3.0)  # the page is served
            if view is not None and with_browser:  # checked at each line of the demo's progress
                exited = None if browser is None else reaped_cpu_seconds(browser, block=False)
                if browser is None or exited is not None:
                    browser_cpu += exited or 0.0
                    browser = subprocess.Popen(
                        browser_command(scratch / "chromium"), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
                    )
                    launches += 1
        demo.wait()
        wall = time.monotonic() - started
    finally:
        if browser is not None:
            browser_cpu += stop(browser)
        if view is not None:
            view_cpu = stop(view)
    if demo.returncode != 0:
        raise RuntimeError(f"the demo failed ({demo.returncode}); its output is in {out}")
    results = json.loads((out / "results.json").read_text())
    return {
        "mode": mode,
        "wall_time_s": round(wall, 1),
        "demo_wall_time_s": round(results["wall_time_s"], 1),
        "phases_wall_time_s": {name: phase["wall_time_s"] for name, phase in results["phases"].items()},
        "view_cpu_s": round(view_cpu, 1) if with_view else None,
        "browser_cpu_s": round(browser_cpu, 1) if with_browser else None,
        "browser_launches": launches,
        "loadavg_before": load_before,
        "loadavg_after": os.getloadavg(),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=1, help="demos of each mode, in turn")
    parser.add_argument("--modes", nargs="+", choices=MODES, default=list(MODES))
    args = parser.parse_args()
    scratch = Path(tempfile.mkdtemp(prefix="view_on_demo_"))
    runs = []
    for _ in range(args.runs):
        for mode in args.modes:
            runs.append(run_demo(mode, scratch))
            print(json.dumps(runs[-1]), flush=True)

    def mean_wall(mode: str) -> float:
        walls = [r["demo_wall_time_s"] for r in runs if r["mode"] == mode]
        return sum(walls) / len(walls)

    result = {
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "runs": runs,
        "demo_wall_time_ratio_to_alone": {
            mode: round(mean_wall(mode) / mean_wall("alone"), 3) for mode in args.modes if "alone" in args.modes
        },
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform()},
    }
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "view_on_demo.json").write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))
    print(f"the demos' outputs (bags of every transport among them) are in {scratch}")


if __name__ == "__main__":
    main()
