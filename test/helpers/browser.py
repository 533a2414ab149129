"""Debian's Chromium, headless with software WebGL, as a person's browser in the tests of the web view."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np

WINDOW = (1400, 900)  # px; a narrower window folds the view's panel away


def _chromium(url: str, budget_ms: int, *mode: str) -> list[str]:
    chromium = shutil.which("chromium")
    assert chromium, "Debian's chromium is not installed (scripts/setup.sh installs it)"
    return [
        chromium,
        "--headless=new",
        "--no-sandbox",
        "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader",
        f"--window-size={WINDOW[0]},{WINDOW[1]}",
        f"--virtual-time-budget={budget_ms}",
        *mode,
        url,
    ]


def screenshot(url: str, path: Path, budget_ms: int = 6000) -> np.ndarray:
    """The page as Chromium renders it after `budget_ms` of its time, (H, W, 3) uint8."""
    import imageio.v3 as iio

    subprocess.run(_chromium(url, budget_ms, f"--screenshot={path}"), capture_output=True, timeout=120, check=True)
    return iio.imread(path)[..., :3]


def page_text(url: str, budget_ms: int = 6000) -> str:
    """The page's DOM as Chromium has built it after `budget_ms`."""
    command = _chromium(url, budget_ms, "--dump-dom")
    return subprocess.run(command, capture_output=True, text=True, timeout=120, check=True).stdout


def page_text_with(url: str, needle: str) -> str:
    """The page's DOM once it holds `needle` (its state arrives over a websocket after the load), or the last."""
    for budget_ms in (6000, 10000, 15000):
        text = page_text(url, budget_ms)
        if needle in text:
            break
    return text
