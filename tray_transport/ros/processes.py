"""Start the suite's nodes as separate processes for the command-line tool (collect, demo).

What `ros2 launch` does on a full ROS install, for machines that have only the wheels: each
node runs `python -m <module> --ros-args ...` in its own process, inheriting the loopback DDS
settings of `tray_transport.ros.environment`; its output goes line by line to `<log_dir>/<name>.log`
(unbuffered, so a crash loses none of it); `start` returns once the node has printed its
ready line; `stop_all` sends SIGINT (the nodes' clean Ctrl-C path), then SIGKILL after a grace
period. `NodeProcesses(log_dir, namespace="/cell1")` starts every node under that namespace
(`-r __ns:=/cell1`): their relative names (joint_states, plan_transport, ~/calibrate, ...)
resolve in it, so two such sets of processes on one domain do not cross.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

from tray_transport.resources import CONFIG_DIR

# s for a node to say it is up: on a 2-core machine at load 10 its imports alone (scipy, torch, pinocchio)
# can take over 60 s.
NODE_START_TIMEOUT = 180.0


def module_command(module: str, *args: str) -> list[str]:
    """`python -m module args...` with this interpreter."""
    return [sys.executable, "-m", module, *args]


def node_environment(**overrides: str) -> dict[str, str]:
    """This process's environment (loopback DDS included) for a node process, with unbuffered
    output so that a crash loses none of it, and `overrides`."""
    return dict(os.environ, PYTHONUNBUFFERED="1", RCUTILS_LOGGING_BUFFERED_STREAM="0", **overrides)


def ros_arguments(params_file: str | None = None, parameters: dict | None = None, namespace: str = "") -> list[str]:
    """`--ros-args` for a namespace (`-r __ns:=`), a parameters file (a name in config/ or a path) and
    `-p name:=value` overrides."""
    args = ["--ros-args"]
    if namespace:
        args += ["-r", f"__ns:={namespace}"]
    if params_file:
        path = Path(params_file)
        args += ["--params-file", str(path if path.is_absolute() or path.exists() else CONFIG_DIR / params_file)]
    for name, value in (parameters or {}).items():
        if isinstance(value, bool):
            value = "true" if value else "false"
        elif isinstance(value, (list, tuple)):
            value = "[" + ", ".join(repr(float(x)) for x in value) + "]"
        args += ["-p", f"{name}:={value}"]
    return args


class NodeProcesses:
    """The node processes started here, in `namespace` ("" = the root namespace), stopped together."""

    def __init__(self, log_dir: Path, namespace: str = ""):
        self.log_dir, self.namespace = Path(log_dir), namespace
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.processes: dict[str, subprocess.Popen] = {}

    def start(
        self,
        name: str,
        module: str,
        ready: str,
        params_file: str | None = None,
        parameters: dict | None = None,
        timeout: float = NODE_START_TIMEOUT,
    ) -> subprocess.Popen:
        """Start `module` as node `name`; returns once a log line matches `ready` within `timeout` s
        (RuntimeError if not)."""
        log_path = self.log_dir / f"{name}.log"
        with open(log_path, "a", encoding="utf-8") as log:
            process = subprocess.Popen(
                module_command(module, *ros_arguments(params_file, parameters, self.namespace)),
                stdout=log,
                stderr=subprocess.STDOUT,
                env=node_environment(),
            )
        self.processes[name] = process
        pattern, deadline = re.compile(ready), time.monotonic() + timeout
        while time.monotonic() < deadline:
            if any(pattern.search(line) for line in log_path.read_text(encoding="utf-8").splitlines()):
                return process
            if process.poll() is not None:
                break
            time.sleep(0.05)
        tail = "\n".join(log_path.read_text(encoding="utf-8").splitlines()[-20:])
        self.stop_all()
        raise RuntimeError(f"{name} ({module}) did not come up within {timeout} s; its log {log_path} ends:\n{tail}")

    def stop_all(self, grace: float = 10.0) -> dict[str, int]:
        """SIGINT to every process still running, SIGKILL after `grace` s; their exit codes."""
        for process in self.processes.values():
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        codes = {}
        for name, process in self.processes.items():
            try:
                codes[name] = process.wait(timeout=grace)
            except subprocess.TimeoutExpired:
                process.kill()
                codes[name] = process.wait()
        self.processes.clear()
        return codes


def start_simulated_workcell(
    processes: NodeProcesses,
    data_dir: Path,
    fast: bool = True,
    detector: bool = True,
    mic_capture: bool = True,
    driver_parameters: dict | None = None,
) -> str:
    """The mock driver (physics, microphone), mic_capture_node on its stream, slip_detector_node on that.

    The microphone path is the real one: the driver's synthetic signal on mock/contact_mic,
    republished by mic_capture_node (source 'sim') on audio/contact_mic, heard by the detector.
    Returns the audio topic (relative: in the processes' namespace). In fast mode the driver
    publishes /clock and the detector runs on simulated time (mic_capture_node keeps the
    source's stamps and needs no clock); the caller's own node must set use_sim_time too.
    """
    processes.start(
        "mock_ur5e_driver",
        "tray_transport.ros.mock_ur5e_driver_node",
        "driver up",
        "mock_ur5e_driver.yaml",
        {"fast_mode": fast, **(driver_parameters or {})},
    )
    audio_topic = "mock/contact_mic"
    if mic_capture:
        processes.start(
            "mic_capture",
            "tray_transport.ros.mic_capture_node",
            "mic capture up",
            "mic_capture.yaml",
            {"source": "sim", "sim_topic": audio_topic, "record_dir": str(Path(data_dir) / "recordings")},
        )
        audio_topic = "audio/contact_mic"
    if detector:
        processes.start(
            "slip_detector",
            "tray_transport.ros.slip_detector_node",
            "slip detector up",
            None,
            {"audio_topic": audio_topic, "data_dir": str(Path(data_dir) / "noise"), "use_sim_time": fast},
        )
    return audio_topic
