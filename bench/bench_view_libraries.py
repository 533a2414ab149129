"""Benchmark: what a live web view costs the machine it runs on, with viser and with rerun-sdk, on the
same stream — the trial behind `tray-transport view`'s choice of library (issue #20).

The stream is what the view shows of a running cell: the arm as 7 line segments and 2 objects at
50 Hz, a detector score and a friction margin at 50 Hz, and the spectrogram (128 x 256 RGB) at
10 Hz. One headless Chromium (Debian's, software WebGL) is connected to the page while it runs, so
that the server really sends. Measured over --seconds: the serving process's CPU time per second of
stream (user + system, os.times), its peak RSS, whether the page rendered anything (the screenshot
at the end is not a blank page: its number of distinct colours), and the library's installed size.

Run one library per interpreter (rerun-sdk is 186 MB and not in requirements.txt; install it in a
scratch venv to repeat the trial):
    .venv/bin/python bench/bench_view_libraries.py viser
    /tmp/rrvenv/bin/python bench/bench_view_libraries.py rerun
Writes bench/results/view_library_<library>.json with the command and the machine's load.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
RATE_HZ, SPECTROGRAM_HZ = 50.0, 10.0
PORT = 8790


def arm_points(t: float) -> np.ndarray:
    """(7, 2, 3) segments of a moving 7-link chain (m): a stand-in for the arm's link origins."""
    angles = 0.5 * np.sin(t + np.arange(8))
    origins = np.cumsum(np.column_stack([np.cos(angles) * 0.15, np.sin(angles) * 0.15, np.full(8, 0.08)]), axis=0)
    return np.stack([origins[:-1], origins[1:]], axis=1)


def spectrogram(t: float) -> np.ndarray:
    rng = np.random.default_rng(int(t * 10))
    return (rng.random((128, 256, 3)) * 255).astype(np.uint8)


class ViserStream:
    def __init__(self):
        import viser

        self.server = viser.ViserServer(host="127.0.0.1", port=PORT, verbose=False)
        self.url = f"http://127.0.0.1:{PORT}"
        self.arm = self.server.scene.add_line_segments("/arm", arm_points(0.0), (60, 60, 200), thickness=0.02)
        self.objects = [self.server.scene.add_icosphere(f"/object{i}", radius=0.02) for i in range(2)]
        self.image = self.server.gui.add_image(spectrogram(0.0), label="spectrogram", format="jpeg")
        x = np.zeros(1)
        self.plot = self.server.gui.add_uplot(
            (x, x, x), (viser.uplot.Series(label="t"), viser.uplot.Series(label="score"), viser.uplot.Series(label="m"))
        )
        self.times, self.values = [], []

    def step(self, t: float, with_image: bool) -> None:
        with self.server.atomic():
            self.arm.points = arm_points(t)
            for i, handle in enumerate(self.objects):
                handle.position = (0.3 + 0.01 * i, 0.1 * np.sin(t), 0.5)
        self.times.append(t)
        self.values.append(np.sin(t))
        keep = slice(-500, None)
        self.plot.data = (np.array(self.times[keep]), np.array(self.values[keep]), np.cos(self.times[keep]))
        if with_image:
            self.image.image = spectrogram(t)


class RerunStream:
    def __init__(self):
        import rerun as rr

        self.rr = rr
        rr.init("tray_transport_view_bench")
        grpc = rr.serve_grpc()
        rr.serve_web_viewer(web_port=PORT, open_browser=False, connect_to=grpc)
        self.url = f"http://127.0.0.1:{PORT}/?url={grpc.replace(':', '%3A').replace('/', '%2F')}"

    def step(self, t: float, with_image: bool) -> None:
        rr = self.rr
        rr.set_time("cell", duration=t)
        rr.log("world/arm", rr.LineStrips3D(arm_points(t)))
        rr.log("world/objects", rr.Points3D([[0.3, 0.1 * np.sin(t), 0.5], [0.31, 0.1 * np.sin(t), 0.5]], radii=0.02))
        rr.log("score", rr.Scalars(np.sin(t)))
        rr.log("margin", rr.Scalars(np.cos(t)))
        if with_image:
            rr.log("spectrogram", rr.Image(spectrogram(t)).compress(jpeg_quality=80))


def browser(url: str, seconds: float, screenshot: Path) -> subprocess.Popen:
    """Headless Chromium on `url` for `seconds`, then a screenshot."""
    command = [
        shutil.which("chromium") or "chromium",
        "--headless=new",
        "--no-sandbox",
        "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader",
        "--window-size=1280,800",
        f"--virtual-time-budget={int(seconds * 1000)}",
        f"--screenshot={screenshot}",
        url,
    ]
    return subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def distinct_colours(png: Path) -> int:
    if not png.exists():
        return 0
    try:
        import imageio.v3 as iio
    except ImportError:
        return -1
    image = iio.imread(png)[..., :3].reshape(-1, 3)
    return int(len(np.unique(image, axis=0)))


def installed_mb(distribution: str) -> float:
    files = importlib.metadata.distribution(distribution).files or []
    root = Path(importlib.metadata.distribution(distribution).locate_file(""))
    return sum((root / f).stat().st_size for f in files if (root / f).is_file()) / 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("library", choices=("viser", "rerun"))
    parser.add_argument("--seconds", type=float, default=30.0)
    args = parser.parse_args()
    load_start = os.getloadavg()
    stream = ViserStream() if args.library == "viser" else RerunStream()
    with tempfile.TemporaryDirectory() as scratch:
        screenshot = Path(scratch) / "page.png"
        page = browser(stream.url, args.seconds, screenshot)
        time.sleep(3.0)  # the page loads and connects
        cpu0, wall0 = os.times(), time.monotonic()
        steps, t = 0, 0.0
        while time.monotonic() - wall0 < args.seconds:
            t = steps / RATE_HZ
            stream.step(t, with_image=steps % int(RATE_HZ / SPECTROGRAM_HZ) == 0)
            steps += 1
            time.sleep(max(0.0, wall0 + steps / RATE_HZ - time.monotonic()))
        cpu1, wall = os.times(), time.monotonic() - wall0
        page.wait(timeout=120)
        colours = distinct_colours(screenshot)
    distribution = "viser" if args.library == "viser" else "rerun-sdk"
    result = {
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "library": distribution,
        "version": importlib.metadata.version(distribution),
        "installed_mb": round(installed_mb(distribution), 1),
        "seconds": round(wall, 2),
        "updates": steps,
        "server_cpu_per_s": round((cpu1.user + cpu1.system - cpu0.user - cpu0.system) / wall, 4),
        "server_peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        "page_distinct_colours": colours,
        "machine": {
            "cpus": os.cpu_count(),
            "platform": platform.platform(),
            "load_average_start": load_start,
            "load_average_end": os.getloadavg(),
        },
    }
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / f"view_library_{args.library}.json").write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))
    os._exit(0)  # rerun's servers and viser's threads


if __name__ == "__main__":
    main()
