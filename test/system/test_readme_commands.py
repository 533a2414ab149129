"""The README's first command line, as written, on a fresh clone of the committed tree.

The line is read from README.md (its first ```bash block), so the two cannot drift: its first
command is run in the clone's root as written (`scripts/setup.sh`), then every executable it
goes on to name is run as written (`.venv/bin/tray-transport`) with `--help`, alone and after
its arguments (`demo --help`; the demo itself takes minutes).

A first set-up makes a 2.7 GB venv from the wheels and builds the interfaces: 4.6 min here on a
loaded 2-core machine (the interfaces' build alone, rerun: 3.9 min), too long for every test
run. The clone's `.venv` is therefore made by this test as a venv layered on the one running
the tests: an empty venv whose site-packages adds this venv's (a .pth file) and whose
processes keep this process's library path, with this venv's stamps of the requirements and
interfaces steps, which the clone's set-up checks against its own inputs as on any second run.
Exercised as on a fresh clone: the clone's setup.sh from the start to its end (the Debian
package check, the requirements and interfaces hash checks, the editable install of the clone
into its own venv with its setup.cfg, the links in .venv/bin, the import check) and the
executables the README names. Not exercised: creating the venv, installing requirements.txt
and building tray_transport_interfaces.
"""

import os
import re
import shlex
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SETUP_STEPS_PROVIDED_BY_THE_LAYER = ("requirements", "interfaces")  # stamp names in scripts/setup.sh


def readme_first_command_line() -> list[list[str]]:
    """The commands (argument lists) of the first line of README.md's first ```bash block."""
    block = re.search(r"^```bash\n(.*?)^```", (REPO / "README.md").read_text(encoding="utf-8"), re.S | re.M)
    assert block, "README.md has no ```bash block"
    line = block.group(1).strip().splitlines()[0]
    return [shlex.split(command, comments=True) for command in line.split("&&")]


def readme_venv_executables() -> set[str]:
    """Every `.venv/bin/<name>` the README tells a reader to run."""
    return set(re.findall(r"\.venv/bin/([\w.-]+)", (REPO / "README.md").read_text(encoding="utf-8")))


def clean_environment() -> dict[str, str]:
    """This process's environment without what points Python at this tree or this venv.

    LD_LIBRARY_PATH and the ROS wheels' bootstrap flag stay: the layered venv's ROS libraries
    are this venv's, found through them.
    """
    return {
        k: v
        for k, v in os.environ.items()
        if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV", "TRAY_TRANSPORT_VENV")
    }


def git(*args, cwd=REPO) -> str:
    return subprocess.run(["git", *args], cwd=cwd, check=True, capture_output=True, text=True).stdout.strip()


@pytest.fixture(scope="module")
def clone(tmp_path_factory):
    """A clone of this tree's HEAD whose .venv is layered on this venv, set up by its setup.sh."""
    commands = readme_first_command_line()
    assert commands[0] == ["scripts/setup.sh"], f"the README's first command is no longer the set-up: {commands}"
    stamps = Path(sys.prefix) / ".tray_transport_stamps"
    missing = [s for s in SETUP_STEPS_PROVIDED_BY_THE_LAYER if not (stamps / s).is_file()]
    assert not missing, f"this venv ({sys.prefix}) was not made by scripts/setup.sh: no stamps {missing}"

    root = tmp_path_factory.mktemp("fresh") / "tray_transport"
    git("clone", "--quiet", "--no-checkout", str(REPO), str(root))
    git("checkout", "--quiet", git("rev-parse", "HEAD"), cwd=root)

    venv = root / ".venv"
    subprocess.run([Path(sys.base_prefix) / "bin" / "python3", "-m", "venv", "--without-pip", venv], check=True)
    where = "import sysconfig; print(sysconfig.get_path('purelib'))"
    site_packages = subprocess.run(
        [venv / "bin" / "python", "-c", where], check=True, capture_output=True, text=True
    ).stdout.strip()
    layer = f"import site; site.addsitedir({sysconfig.get_path('purelib')!r})\n"
    Path(site_packages, "tray_transport_test_layer.pth").write_text(layer)  # after the clone's easy-install.pth
    (venv / ".tray_transport_stamps").mkdir()
    for step in SETUP_STEPS_PROVIDED_BY_THE_LAYER:
        shutil.copy(stamps / step, venv / ".tray_transport_stamps" / step)

    setup = subprocess.run(commands[0], cwd=root, env=clean_environment(), capture_output=True, text=True, timeout=600)
    output = setup.stdout + setup.stderr
    print(f"{shlex.join(commands[0])} in {root}:\n{output}")
    for other_step in ("installing requirements.txt", "building tray_transport_interfaces"):
        assert f"[setup] {other_step}" not in output, (
            f"{sys.prefix} was set up for other inputs than this tree's: run scripts/setup.sh\n{output}"
        )
    assert setup.returncode == 0, output
    assert "installing tray_transport (editable)" in output, output
    return root, commands[1:]


def test_the_readmes_executables_run_as_written_on_a_fresh_clone(clone):
    root, commands = clone
    assert commands, "the README's first line runs nothing after the set-up"
    for command in commands:
        for words in ([], command[1:]):  # `.venv/bin/tray-transport --help`, `.venv/bin/tray-transport demo --help`
            args = [command[0], *words, "--help"]
            result = subprocess.run(
                args, cwd=root, env=clean_environment(), capture_output=True, text=True, timeout=120
            )
            assert result.returncode == 0, f"{shlex.join(args)}: {result.stderr}"
            assert "Traceback" not in result.stderr, result.stderr
            if Path(command[0]).name == "tray-transport":
                assert result.stdout.startswith(" ".join(["usage: tray-transport", *words])), result.stdout


def test_the_executables_run_the_clones_code_from_its_own_venv(clone):
    root, _ = clone
    venv = root / ".venv"
    executable = venv / "bin" / "tray-transport"
    assert executable.resolve() == (venv / "lib" / "tray_transport" / "tray-transport").resolve()
    assert executable.read_text().splitlines()[0] == f"#!{venv / 'bin' / 'python'}"
    where = subprocess.run(
        [venv / "bin" / "python", "-c", "import tray_transport; print(tray_transport.__file__)"],
        cwd="/",
        env=clean_environment(),
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    assert Path(where) == root / "tray_transport" / "__init__.py"


def test_every_venv_executable_the_readme_names_is_installed_in_bin_and_lib(clone):
    root, _ = clone
    venv = root / ".venv"
    named = readme_venv_executables()
    assert {"tray-transport", "mic_capture_node", "python"} <= named  # the parse still finds them
    for name in named:
        assert os.access(venv / "bin" / name, os.X_OK), f".venv/bin/{name}, named by the README, is not there"
    for name in named - {"python"}:  # ros2 run and the launch files look in lib/<package>
        assert os.access(venv / "lib" / "tray_transport" / name, os.X_OK), f".venv/lib/tray_transport/{name} missing"
