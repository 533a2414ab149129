"""trainer_node: logs every slip event durably and trains friction models on request.

Subscribes /slip_events (SlipEvent, reliable, transient local: the slip detector's history
brings the events published while this node was down) and appends each event to a JSON-lines
log, fsynced per event; an event the log already holds (tray_transport.event_log.slip_identity)
is not appended again, so a restart never logs one twice. /train_friction_model
(TrainFrictionModel) selects logged events, fits alpha(|v|) (tray_transport.learning), saves
the weights and publishes a FrictionModel on /friction_model (reliable, transient local),
which the planner takes without a restart.
Degenerate data is refused with the reason and the previous model stays in force. At start
the latest saved version of every model is published again.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from tray_transport_interfaces.msg import FrictionModel as FrictionModelMsg
from tray_transport_interfaces.msg import SlipEvent
from tray_transport_interfaces.srv import TrainFrictionModel

from tray_transport.event_log import LoggedSlip, SlipLog, check_slip, slip_identity
from tray_transport.friction import STANDARD_GRAVITY
from tray_transport.learning import DegenerateData, TrainedAlpha, load_alpha, train_alpha
from tray_transport.nodes.conversions import time_to_nanoseconds
from tray_transport.nodes.qos import SLIP_EVENTS_TOPIC, slip_events_subscriber_qos
from tray_transport.nodes.runner import run_node

RESERVED_NAMES = ("none", "coulomb", "learned")
_VERSIONED = re.compile(r"^(?P<name>.+)_v(?P<version>\d+)\.pt$")
_MODEL_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")  # a file name on any file system


class TrainerNode(Node):
    def __init__(self):
        super().__init__("trainer")
        param = self._parameter
        data_dir = Path(param("data_dir", str(Path.home() / ".ros" / "tray_transport"),
                              "Event log and models live here ('~' is expanded)")).expanduser()
        self.log_path = data_dir / "slip_events.jsonl"
        self.models_dir = data_dir / "models"
        self.min_samples = param("min_samples", 5, "Fewest slip events a model is trained on")
        self.epochs = param("epochs", 1500, "Training epochs (full batch)")
        self.seed = param("seed", 0, "Training seed (split, initialisation, dropout)")
        self.log = SlipLog(self.log_path)
        events, torn = SlipLog.read(self.log_path)
        # What the log holds already: the detector's transient-local history sends a restarted
        # trainer every event it still keeps, logged or not. Only _on_slip adds to it, and it
        # runs in the node's default (mutually exclusive) callback group: one at a time.
        self._logged = {slip_identity(e) for e in events}
        self.duplicates = 0
        self.models_dir.mkdir(parents=True, exist_ok=True)

        latched = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._model_pub = self.create_publisher(FrictionModelMsg, "/friction_model", latched)
        # Keep-all (a burst waits in the queue), transient local (the events missed while down).
        self.create_subscription(SlipEvent, SLIP_EVENTS_TOPIC, self._on_slip, slip_events_subscriber_qos())
        self.create_service(
            TrainFrictionModel, "/train_friction_model", self._on_train, callback_group=MutuallyExclusiveCallbackGroup()
        )
        republished = self._republish_saved_models()
        self.get_logger().info(
            f"trainer up: {len(events)} slip events in {self.log_path}"
            + (f" ({torn} torn lines skipped)" if torn else "")
            + f", {republished} saved models republished"
        )

    def _parameter(self, name, default, description):
        return self.declare_parameter(name, default, ParameterDescriptor(description=description, read_only=True)).value

    def _on_slip(self, msg: SlipEvent) -> None:
        event = LoggedSlip(
            stamp_ns=time_to_nanoseconds(msg.header.stamp),
            onset_ns=time_to_nanoseconds(msg.onset_time),
            object_name=msg.object_name,
            material=msg.material,
            mu_s=msg.mu_s,
            speed=msg.speed,
            acceleration=msg.acceleration,
            alpha=msg.alpha,
            score=msg.score,
        )
        try:
            check_slip(event)
        except ValueError as error:
            self.get_logger().warning(f"not logging a slip event of '{msg.object_name}': {error}", throttle_duration_sec=2.0)
            return
        identity = slip_identity(event)
        if identity in self._logged:
            self.duplicates += 1
            self.get_logger().info(
                f"{self.duplicates} slip events already in the log not logged again", throttle_duration_sec=5.0
            )
            return
        self.log.append(event)
        self._logged.add(identity)

    def _saved(self) -> dict[str, list[tuple[int, Path]]]:
        saved: dict[str, list[tuple[int, Path]]] = {}
        for path in self.models_dir.glob("*.pt"):
            match = _VERSIONED.match(path.name)
            if match:
                saved.setdefault(match["name"], []).append((int(match["version"]), path))
        return {name: sorted(items) for name, items in saved.items()}

    def _republish_saved_models(self) -> int:
        count = 0
        for name, versions in self._saved().items():
            for version, path in reversed(versions):  # newest readable version of each name
                try:
                    self._model_pub.publish(self._message(load_alpha(path), path))
                    count += 1
                    break
                except ValueError as error:
                    self.get_logger().warn(f"skipping saved model {path}: {error}")
        return count

    def _message(self, trained: TrainedAlpha, path: Path) -> FrictionModelMsg:
        info = trained.info
        speeds, alphas = trained.exported().curve()
        msg = FrictionModelMsg(
            name=info.name, version=info.version, material=info.material, mu_s=info.mu_s,
            speeds=speeds.tolist(), alphas=alphas.tolist(), weights_path=str(path.resolve()),
            num_training_samples=info.num_samples, validation_error=info.validation_rmse,
        )
        msg.header.stamp = self.get_clock().now().to_msg()
        return msg

    def _on_train(self, request: TrainFrictionModel.Request, response: TrainFrictionModel.Response):
        def refuse(reason: str):
            response.success, response.message = False, reason
            self.get_logger().warn(f"training refused: {reason}")
            return response

        if request.name in RESERVED_NAMES or not _MODEL_NAME.fullmatch(request.name):
            return refuse(
                f"model name {request.name[:80]!r} is reserved {RESERVED_NAMES} or not 1-64 letters, digits, "
                "'_', '-' or '.' starting with a letter or digit"
            )
        if not (math.isfinite(request.mu_s) and 0.0 < request.mu_s <= 2.0):
            return refuse(f"mu_s must be in (0, 2], got {request.mu_s}")
        events, _ = SlipLog.read(self.log_path)
        since = time_to_nanoseconds(request.since)
        chosen = [
            e for e in events
            if (not request.material or e.material == request.material)
            and (not request.object_name or e.object_name == request.object_name)
            and e.stamp_ns >= since
        ]
        speeds = np.array([e.speed for e in chosen])
        alphas = np.array([e.acceleration / (request.mu_s * STANDARD_GRAVITY) for e in chosen])
        previous = self._saved().get(request.name, [])
        version = previous[-1][0] + 1 if previous else 1
        try:
            trained = train_alpha(
                speeds, alphas, name=request.name, material=request.material, mu_s=request.mu_s, version=version,
                provenance=f"{len(chosen)} of {len(events)} events in {self.log_path}", seed=self.seed, epochs=self.epochs,
                min_samples=self.min_samples,
            )
        except DegenerateData as error:
            return refuse(f"{error} (selected {len(chosen)} of {len(events)} logged events)")
        path = trained.save(self.models_dir / f"{request.name}_v{version}.pt")
        response.model = self._message(trained, path)
        self._model_pub.publish(response.model)
        response.success = True
        response.message = (
            f"model '{request.name}' v{version} from {len(chosen)} events: validation RMSE "
            f"{trained.info.validation_rmse:.4f}, alpha {min(response.model.alphas):.3f}-{max(response.model.alphas):.3f}"
        )
        self.get_logger().info(response.message)
        return response

    def destroy_node(self):
        self.log.close()
        return super().destroy_node()


def main(args=None):
    run_node(TrainerNode, args, make_executor=lambda: MultiThreadedExecutor(num_threads=2))


if __name__ == "__main__":
    main()
