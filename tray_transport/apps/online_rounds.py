"""The demo's online rounds: the workcell's loop live (hear, log, retrain, replan), round after round.

After the paper's evaluation, trainer_node's online refresh is switched on and every configuration
is transported again, planned with the latest version of the learned model for its material (the
model trained on it, else CAPPED_AT, the most conservative of the paper's): each transport is heard
(the detector's SlipEvents go to the trainer's log as operation events), the trainer refreshes a
model once enough new events of its material are in (learning.online_refresh), and the next round's
plans use whatever version it published. Rounds go on until the mean displacement stops improving
by `improvement_mm` or the round budget is spent.

Pure parts (the settings, the choice of model, a round's summary, when to stop) are plain functions;
`TrainerWatch` follows the trainer over ROS (its published models and its /diagnostics).
"""

from __future__ import annotations

import dataclasses
import threading
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from tray_transport_interfaces.msg import FrictionModel

from tray_transport.apps.demo_protocol import CAPPED_AT, summarise


@dataclasses.dataclass(frozen=True)
class OnlineRounds:
    """config/demo.yaml's `online_rounds` (or its `quick` variant)."""

    rounds: int  # the round budget
    executions: int  # per configuration and round
    improvement_mm: float  # a round that lowers the mean displacement by less than this ends the rounds
    refresh_after_events: int  # the trainer's refresh_after_events during the rounds

    @classmethod
    def load(cls, path, quick: bool = False) -> OnlineRounds:
        import yaml

        with open(path, encoding="utf-8") as stream:
            raw = yaml.safe_load(stream)
        section = dict(raw["online_rounds"])
        if quick:
            section.update(raw["quick"].get("online_rounds", {}))
        rounds = cls(
            int(section["rounds"]),
            int(section["executions"]),
            float(section["improvement_mm"]),
            int(section["refresh_after_events"]),
        )
        if rounds.rounds < 1 or rounds.executions < 1 or rounds.refresh_after_events < 1:
            raise ValueError(f"online_rounds needs at least one round, execution and event: {rounds}")
        return rounds


def model_for(material: str, training: dict) -> str:
    """The learned model a configuration of `material` is planned with in the rounds: the one trained on
    that material (training: model name -> material), else CAPPED_AT."""
    return next((name for name, trained_on in training.items() if trained_on == material), CAPPED_AT)


def summarise_round(transports: list[dict], oracle: dict) -> dict:
    """Per configuration (keyed by its name): model, model_version, duration_s, duration_ratio (to the
    oracle's duration, None without one), displacement_mm (mean over executions and objects), falls,
    executions, and how many of them slid and were heard. A round plans each configuration once, with
    one model: demo_protocol.summarise's one cell per configuration."""
    out: dict = {}
    for name, methods in summarise(transports).items():
        ((model, cell),) = methods.items()
        mine = [t for t in transports if t["configuration"] == name]
        oracle_duration = (oracle.get(name) or {}).get("duration_s")
        out[name] = {
            "model": model,
            "model_version": mine[-1]["model_version"],
            "duration_s": cell["duration_s"],
            "duration_ratio": cell["duration_s"] / oracle_duration if oracle_duration else None,
            "displacement_mm": cell["mean_displacement_mm"],
            "falls": cell["falls"],
            "executions": cell["executions"],
            "slid": int(sum(t["slid"] for t in mine)),
            "heard": int(sum(t["hearing"]["heard"] for t in mine)),
        }
    return out


def mean_displacement(round_summary: dict) -> float:
    """The mean over configurations of a round's mean displacement, mm."""
    return float(np.mean([cell["displacement_mm"] for cell in round_summary.values()]))


def should_stop(means: list[float], budget: int, improvement_mm: float) -> bool:
    """Whether the rounds end after the last of `means` (each round's mean displacement, mm): the budget
    is spent, or the last round lowered it by less than improvement_mm."""
    if len(means) >= budget:
        return True
    return len(means) >= 2 and means[-2] - means[-1] < improvement_mm


class TrainerWatch:
    """The trainer as seen from outside: the latest FrictionModel of each name on `friction_model`
    (transient local: the ones published before this started too) and its /diagnostics report."""

    def __init__(self, node: Node, trainer: str = "trainer"):
        self.trainer = trainer
        self._lock = threading.Lock()
        self.models: dict[str, FrictionModel] = {}
        self._report: dict[str, str] = {}
        self._reports = 0
        latched = QoSProfile(
            depth=50, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
        )
        node.create_subscription(FrictionModel, "friction_model", self._on_model, latched)
        node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 50)

    def _on_model(self, msg: FrictionModel) -> None:
        with self._lock:
            known = self.models.get(msg.name)
            if known is None or msg.version > known.version:
                self.models[msg.name] = msg

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name.startswith(f"{self.trainer}:"):
                with self._lock:
                    self._report = {kv.key: kv.value for kv in status.values}
                    self._reports += 1

    def latest(self, name: str) -> FrictionModel | None:
        with self._lock:
            return self.models.get(name)

    def wait_until_idle(self, timeout: float = 180.0, quiet_reports: int = 3) -> dict:
        """Until `quiet_reports` reports in a row say no refresh is running, no event waits to be
        written and the events logged and refreshes counted did not change; returns the last report
        (empty when none came within `timeout` s)."""
        deadline = time.monotonic() + timeout
        seen, quiet, previous = -1, 0, None
        while time.monotonic() < deadline and quiet < quiet_reports:
            with self._lock:
                count, report = self._reports, dict(self._report)
            if count != seen and report:
                seen = count
                state = tuple(report.get(k) for k in ("events_in_log", "online_refreshes", "refreshes_refused"))
                idle = report.get("refreshing") == "False" and report.get("events_waiting") == "0"
                quiet = quiet + 1 if idle and state == previous else 0
                previous = state
            time.sleep(0.05)
        with self._lock:
            return dict(self._report)


__all__ = ["OnlineRounds", "TrainerWatch", "mean_displacement", "model_for", "should_stop", "summarise_round"]
