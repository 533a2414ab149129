"""`tray-transport`'s arguments: every subcommand's --help, and every missing or invalid argument,
get argparse's usage message (exit 0 and 2), never a traceback, and start nothing.

Each case runs as a subprocess, through `python -m tray_transport.apps.cli` and through the
console script installed in this venv's bin (the `.venv/bin/tray-transport` of the README).
"""

import argparse
import subprocess
import sys
from pathlib import Path

import pytest

from tray_transport.resources import CONFIG_DIR

INSTALLED = Path(sys.prefix) / "bin" / "tray-transport"
EXECUTABLES = {
    "python -m tray_transport.apps.cli": [sys.executable, "-m", "tray_transport.apps.cli"],
    "installed": [str(INSTALLED)],
}
SUBCOMMANDS = ("urdf", "ik", "plan", "sample-run", "collect", "calibrate", "detect", "demo", "view")


def run(executable, *args, cwd=None):
    return subprocess.run([*EXECUTABLES[executable], *args], capture_output=True, text=True, timeout=120, cwd=cwd)


def test_the_tests_cover_every_subcommand():
    from tray_transport.apps.cli import build_parser

    (commands,) = [action for action in build_parser()._actions if isinstance(action, argparse._SubParsersAction)]
    assert set(commands.choices) == set(SUBCOMMANDS)
    assert {args[0] for args, _, _ in INVALID} >= set(SUBCOMMANDS)


def test_the_console_script_is_installed_in_the_venvs_bin():
    assert INSTALLED.is_file() and INSTALLED.stat().st_mode & 0o111, f"{INSTALLED} missing: run scripts/setup.sh"


@pytest.mark.parametrize("executable", EXECUTABLES)
@pytest.mark.parametrize("subcommand", (None, *SUBCOMMANDS))
def test_help_prints_the_usage_and_exits_0(executable, subcommand):
    args = [subcommand, "--help"] if subcommand else ["--help"]
    result = run(executable, *args)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith(f"usage: tray-transport {subcommand or ''}".rstrip()), result.stdout
    assert result.stderr == ""
    if subcommand is None:
        for name in SUBCOMMANDS:
            assert f"    {name} " in result.stdout or f"    {name}\n" in result.stdout


MISSING = [
    ((), "tray-transport", "the following arguments are required: COMMAND"),
    (("ik",), "tray-transport ik", "the following arguments are required: X, Y, Z"),
    (("ik", "0.75", "0.30"), "tray-transport ik", "the following arguments are required: Z"),
    (("collect",), "tray-transport collect", "the following arguments are required: --out"),
    (("calibrate", "--out", "x"), "tray-transport calibrate", "the following arguments are required: BAG"),
    (("detect", "bag"), "tray-transport detect", "the following arguments are required: --calibration"),
]


@pytest.mark.parametrize("executable", EXECUTABLES)
@pytest.mark.parametrize("args, prog, message", MISSING)
def test_a_missing_argument_is_named_in_argparses_message(executable, args, prog, message):
    result = run(executable, *args)
    assert_usage_error(result, prog, message)


def assert_usage_error(result, prog, message):
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr, result.stderr
    assert result.stdout == ""
    assert result.stderr.startswith(f"usage: {prog} "), result.stderr
    assert f"\n{prog}: error: " in result.stderr and message in result.stderr, result.stderr


BAD_GRID = """line: {start: [0.75, 0.30, 0.20], goal: [0.15, 0.80, 0.20]}
acceleration_limits: [2.0]
jerk_limits: [20.0]
executions_per_direction: 2
objects: []
"""

# (arguments, prog when not `tray-transport <subcommand>`, a fragment of the error message);
# {tmp} is a fresh folder, {file} a file in it that is no YAML, {grid} a grid that fails its check.
INVALID = [
    (("bogus",), "tray-transport", "argument COMMAND: invalid choice: 'bogus'"),
    (("urdf", "--config", "{tmp}/missing.yaml"), "", "argument --config: not a robot configuration that loads"),
    (("urdf", "--config", "{file}"), "", "argument --config: not a robot configuration that loads"),
    (("urdf", "--output", "{tmp}/no/such/folder/robot.urdf"), "", "its folder does not exist"),
    (("urdf", "--output", "{tmp}"), "", "it is a folder"),
    (("urdf", "--bogus"), "", "unrecognized arguments: --bogus"),
    (("ik", "a", "0", "0"), "", "argument X: not a number: 'a'"),
    (("ik", "nan", "0", "0.2"), "", "argument X: not a finite number: 'nan'"),
    (("ik", "0.75", "0.3", "0.2", "--seed", "1", "2"), "", "argument --seed: expected 6 arguments"),
    (("ik", "0.75", "0.3", "0.2", "--frame", "tool0"), "", "argument --frame: invalid choice: 'tool0'"),
    (("ik", "0.75", "0.3", "0.2", "0.1"), "", "unrecognized arguments: 0.1"),
    (("plan", "--start", "1", "2"), "", "argument --start: expected 3 arguments"),
    (("plan", "--goal", "0.1", "0.2", "inf"), "", "argument --goal: not a finite number: 'inf'"),
    (("plan", "--friction-model", "learned"), "", "argument --friction-model: invalid choice: 'learned'"),
    (("plan", "--friction-model", "quadratic"), "", "--friction-model quadratic and --alpha-quadratic C go together"),
    (("plan", "--duration", "-1"), "", "argument --duration: must be >= 0, got -1"),
    (("plan", "--max-planning-time", "0"), "", "argument --max-planning-time: must be > 0, got 0"),
    (("plan", "--mu-s", "2.5"), "", "refused: object 'object0': mu_s must be in (0, 2], got 2.5"),
    (("plan", "--output", "{tmp}/no/such/folder/plan.json"), "", "its folder does not exist"),
    (("sample-run", "--duration", "0"), "", "argument --duration: must be > 0, got 0"),
    (("sample-run", "--duration", "x"), "", "argument --duration: not a number: 'x'"),
    (("collect", "--out", "{file}/data"), "", "cannot make the folder"),
    (("collect", "--out", "{tmp}/data", "--grid", "{tmp}/missing.yaml"), "", "argument --grid: not a collection grid"),
    (("collect", "--out", "{tmp}/data", "--grid", "{grid}"), "", "executions_per_direction must be >= 3"),
    (
        ("collect", "--out", "{tmp}/data", "--grid", "{config}/collection.yaml", "--quick"),
        "",
        "argument --quick: not allowed with argument --grid",
    ),
    (("collect", "--out", "{tmp}/data", "--detector", "slip detector"), "", "argument --detector: Invalid node name"),
    (
        ("collect", "--out", "{tmp}/data", "--detector", "a", "--no-detector"),
        "",
        "argument --no-detector: not allowed with argument --detector",
    ),
    (("collect", "--out", "{tmp}/data", "--audio-topic", "audio//mic"), "", "argument --audio-topic: Invalid topic"),
    (("collect", "--out", "{tmp}/data", "--real-time"), "", "--real-time applies only with --start-mock"),
    (("calibrate", "--out", "{file}/calibration", "bag"), "", "argument --out: cannot make the folder"),
    (("detect", "--calibration", "{tmp}", "--mu-s", "0", "bag"), "", "argument --mu-s: must be > 0, got 0"),
    (("detect", "--calibration", "{tmp}", "--centroid", "0", "0", "bag"), "", "argument --centroid: not a number"),
    (("demo", "--out", "{file}"), "", "argument --out: cannot make the folder"),
    (("demo", "--quick", "extra"), "", "unrecognized arguments: extra"),
    (("view", "--port", "0"), "", "argument --port: a port is 1..65535, got 0"),
    (("view", "--port", "http"), "", "argument --port: invalid _port value"),
    (("view", "{tmp}/no_such_bag"), "", "no bag or recording folder at"),
    (("view", "--audio-topic", "bad topic"), "", "argument --audio-topic"),
]


@pytest.mark.parametrize("args, prog, message", INVALID, ids=[" ".join(args) for args, _, _ in INVALID])
def test_an_invalid_argument_gets_argparses_message_and_starts_nothing(tmp_path, args, prog, message):
    (tmp_path / "file").write_text("not: [a, config")
    (tmp_path / "grid.yaml").write_text(BAD_GRID)
    paths = dict(tmp=tmp_path, file=tmp_path / "file", grid=tmp_path / "grid.yaml", config=CONFIG_DIR)
    args = [a.format(**paths) for a in args]
    result = run("python -m tray_transport.apps.cli", *args, cwd=tmp_path)
    assert_usage_error(result, prog or f"tray-transport {args[0]}", message)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "grid.yaml"]  # nothing written, no folder made
