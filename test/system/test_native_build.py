"""The native ROS path: `colcon build --paths <repo> <repo>/msg_defs/*`, then the installed node runs.

Here the venv (ROS 2 Jazzy from wheels) serves as the underlay that /opt/ros/jazzy is on
Ubuntu. The test builds the packages with colcon, checks that node executables land in
lib/tray_transport (where `ros2 run` looks), that the venv-only stand-ins for control_msgs and
tf2_msgs are not built over the underlay's, and starts a node from the install space.
"""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from helpers.ros import NodeProcess

REPO = Path(__file__).resolve().parents[2]
VENV = Path(sys.prefix)


@pytest.fixture(scope="module")
def colcon_install(tmp_path_factory):
    colcon = VENV / "bin" / "colcon"
    if not colcon.exists():
        pytest.skip("colcon is not installed in this environment")
    workspace = tmp_path_factory.mktemp("colcon_ws")
    env = dict(
        os.environ,
        AMENT_PREFIX_PATH=str(VENV),
        CMAKE_PREFIX_PATH=str(VENV),
        PATH=f"{VENV / 'bin'}:{os.environ['PATH']}",
    )
    result = subprocess.run(
        [
            str(colcon),
            "build",
            "--paths",
            str(REPO),
            *(str(p) for p in sorted((REPO / "msg_defs").iterdir()) if (p / "package.xml").exists()),
            "--cmake-args",
            f"-DPython3_EXECUTABLE={sys.executable}",
            "-DBUILD_TESTING=OFF",
        ],
        cwd=workspace,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    yield workspace / "install"
    shutil.rmtree(workspace / "build", ignore_errors=True)


def test_colcon_installs_the_node_executables_under_lib_tray_transport(colcon_install):
    executables = colcon_install / "tray_transport" / "lib" / "tray_transport"
    assert (executables / "mock_ur5e_driver_node").exists()
    share = colcon_install / "tray_transport" / "share"
    assert (share / "ament_index" / "resource_index" / "packages" / "tray_transport").exists()
    assert (share / "tray_transport" / "config" / "ur5e.yaml").exists()
    assert (
        colcon_install / "tray_transport_interfaces" / "share" / "tray_transport_interfaces" / "package.xml"
    ).exists()


def test_colcon_leaves_the_venv_only_stand_ins_to_the_underlay(colcon_install):
    """msg_defs/control_msgs and msg_defs/tf2_msgs hold COLCON_IGNORE: a native install's real packages win."""
    assert (REPO / "msg_defs" / "control_msgs" / "package.xml").exists()
    assert (REPO / "msg_defs" / "tf2_msgs" / "package.xml").exists()
    built = sorted(p.name for p in colcon_install.iterdir() if (p / "share" / p.name / "package.xml").exists())
    assert built == ["tray_transport", "tray_transport_interfaces"]


def test_installed_node_runs_from_the_install_space(colcon_install, monkeypatch):
    site = "lib/python{}.{}/site-packages".format(*sys.version_info[:2])
    paths = [colcon_install / "tray_transport" / site, colcon_install / "tray_transport_interfaces" / site]
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(str(p) for p in paths))
    monkeypatch.setenv(
        "AMENT_PREFIX_PATH",
        os.pathsep.join(
            [str(colcon_install / "tray_transport"), str(colcon_install / "tray_transport_interfaces"), str(VENV)]
        ),
    )
    monkeypatch.chdir(colcon_install.parent)  # not the repo: the config must come from share/
    probe = subprocess.run(
        [
            sys.executable,
            "-c",
            "import tray_transport, tray_transport_interfaces; from tray_transport.resources import CONFIG_DIR; "
            "print(tray_transport.__file__); print(CONFIG_DIR)",
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    module_file, config_dir = probe.stdout.split()
    assert module_file.startswith(str(colcon_install))
    assert config_dir == str(colcon_install / "tray_transport" / "share" / "tray_transport" / "config")
    node = NodeProcess([str(colcon_install / "tray_transport" / "lib" / "tray_transport" / "mock_ur5e_driver_node")])
    try:
        node.wait_for_line("mock ur5e driver up", timeout=30)
    finally:
        assert node.stop() == 0
