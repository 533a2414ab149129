"""Helpers for tests that run nodes in their own processes over (loopback) DDS."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import threading
import time

import pytest

from tray_transport.ros.processes import module_command, node_environment

TEST_DIR = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # test/: its helpers and tests import


class NodeProcess:
    """A node process (a command line), its output lines collected as they come."""

    @classmethod
    def module(cls, module: str, *args: str) -> NodeProcess:
        """Start `python -m module args...` with this interpreter."""
        return cls(module_command(module, *args))

    def __init__(self, command: list[str]):
        python_path = os.pathsep.join(filter(None, [TEST_DIR, os.environ.get("PYTHONPATH")]))
        env = node_environment(PYTHONPATH=python_path)
        self.process = subprocess.Popen(
            command,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env=env,
        )
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.process.stdout:
            self.lines.append(line.rstrip("\n"))

    def wait_for_line(self, pattern: str, timeout: float = 20.0, after: int = 0) -> str:
        """The first output line (from index `after` on) matching `pattern`; fails the test on timeout."""
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for line in self.lines[after:]:
                if regex.search(line):
                    return line
            if self.process.poll() is not None:
                break
            time.sleep(0.02)
        pytest.fail(f"no output matching {pattern!r} within {timeout} s; output:\n" + "\n".join(self.lines[-40:]))

    @property
    def alive(self) -> bool:
        return self.process.poll() is None

    def stop(self) -> int:
        """SIGINT, then SIGKILL after 30 s; the exit status. An unclean exit prints the process's last
        output lines, so that the failing test's captured output says why."""
        if self.alive:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        if self.process.returncode != 0:
            self._reader.join(timeout=5)
            print(f"{self.process.args[:3]} exited with {self.process.returncode}; its last output:")
            print("\n".join(self.lines[-60:]))
        return self.process.returncode


class Topic:
    """Messages of a topic with their arrival times (ns, ROS clock of the test node)."""

    def __init__(self, node, msg_type, name, qos):
        self.node, self.messages, self.arrivals = node, [], []
        self.subscription = node.create_subscription(msg_type, name, self._on_message, qos)

    def _on_message(self, msg):
        self.messages.append(msg)
        self.arrivals.append(self.node.get_clock().now().nanoseconds)

    def wait_for(self, condition, timeout=20.0, about=None):
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                pytest.fail(
                    f"timed out after {timeout} s with {len(self.messages)} messages"
                    + (f": {about()}" if about else "")
                )
            time.sleep(0.02)

    def close(self):
        self.node.destroy_subscription(self.subscription)


def statuses(diagnostics: Topic, name: str, after: int = 0) -> list:
    """The DiagnosticStatus entries named '<name>: ...' in a /diagnostics Topic's reports from
    index `after` on, oldest first."""
    return [
        status
        for report in diagnostics.messages[after:]
        for status in report.status
        if status.name.startswith(name + ":")
    ]


def last_status(diagnostics: Topic, name: str):
    """The latest of them (None before any)."""
    found = statuses(diagnostics, name)
    return found[-1] if found else None


def counters(status) -> dict[str, str]:
    """A DiagnosticStatus's values by key."""
    return {kv.key: kv.value for kv in status.values}


def last_counters(diagnostics: Topic, name: str) -> dict[str, str]:
    """The values of the latest status named '<name>: ...' ({} before any)."""
    status = last_status(diagnostics, name)
    return counters(status) if status else {}
