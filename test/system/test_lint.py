"""ruff's lint and format checks pass on the whole tree (settings: ruff.toml), with the pinned ruff.

Run by hand: .venv/bin/ruff check . && .venv/bin/ruff format --check .
"""

import re
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def ruff(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "ruff", *args, "--no-cache"], cwd=REPO, capture_output=True, text=True, timeout=300
    )


def test_the_ruff_that_runs_is_the_one_pinned_in_requirements():
    (pinned,) = re.findall(r"^ruff==(\S+)$", (REPO / "requirements.txt").read_text(encoding="utf-8"), re.M)
    version = subprocess.run([sys.executable, "-m", "ruff", "--version"], capture_output=True, text=True, check=True)
    assert version.stdout.split() == ["ruff", pinned], f"run scripts/setup.sh: {version.stdout}"


def test_ruff_check_passes_on_the_whole_tree():
    result = ruff("check", ".")
    assert result.returncode == 0, result.stdout + result.stderr


def test_ruff_format_leaves_the_whole_tree_as_it_is():
    result = ruff("format", "--check", "--diff", ".")
    assert result.returncode == 0, result.stdout + result.stderr
