"""trainer_node: logs every slip event durably and trains friction models on request.

Subscribes slip_events (SlipEvent, reliable, transient local: the slip detector's history brings the
events published while this node was down) and appends each event to a JSON-lines log, with the
specific force at the tray origin split along the tray's normal and across it (from the event's tray
acceleration and joint state: a slip heard on a tilted tray is trained on 1 - (mu_s s - ||t||) / (mu_s
g), learning.event_log.demand_ratio, not on ||a|| / (mu_s g)), fsynced per event; an event the log already holds
(tray_transport.learning.event_log.slip_identity) is not appended again, so a restart never logs one
twice. An event that cannot be trained on (tray_transport.learning.event_log.check_slip: NaN, no
acceleration, an object name or material over MAX_NAME_LENGTH characters, ...) is refused with a
rate-limited warning.

A full or read-only disk does not stop the node: an append that fails is undone (no torn line)
and the event waits, in arrival order, in a queue in memory (at most `max_pending_events`;
beyond that the newest are dropped, and the detector's history can bring them again when the
trainer re-matches it, a restart say). The queue is retried every `retry_period` and new
events wait behind it, so once the disk takes writes again every event lands once, in order.
The events waiting are lost if the node dies, unless the detector's history still holds them.

train_friction_model (TrainFrictionModel) selects logged events, fits alpha(|v|)
(tray_transport.learning.alpha_model), checks the fit (alpha_model.check_fit: finite weights, validation RMSE
finite and <= `max_validation_rmse`, alpha(v) finite and in (0, 1]), makes it safe
(tray_transport.learning.safe_alpha: non-increasing, below the heard slips, conservative beyond the
fastest of them as `safe_extrapolation` says; refused if it claims more friction than the events
allow), saves the weights with the safe curve atomically and publishes a FrictionModel on
friction_model (reliable, transient local) whose curve, and what the planner loads from the
weights file, is the safe alpha; the planner takes it without a restart. Degenerate data, a
failed fit or a model that cannot be saved (full disk) is refused with the reason and the
previous model stays in force. At start the latest saved version of every model that passes the
same check is published again (a model saved before the safe alpha existed: its MLP).

Each logged event keeps the background it was heard against (SlipEvent.background: "rehearsed", the
collection's way, or "motion", the cell's own transports; none named reads as rehearsed) and its
confidence; `train_on` picks the events models are trained on by origin (all, collection, operation).

Online refresh (`online_refresh`, off by default; learning.online_refresh has the policy): the latest
model published under each name (trained on request, refreshed, or republished at start) is retrained
on every logged event of its material once `refresh_after_events` new ones are logged since it (or
since the last attempt), warm-started from its weights for `refresh_epochs`, in a thread of its own
(one refresh at a time; a request waits for a refresh in progress, and the other way round). A model
that became due while the refresh was off, or while another one ran, starts within `retry_period`. A
candidate that validates on its held-out events and is no less conservative than the new events is
saved as `<name>_v<N+1>.pt` and published, its provenance saying from how many events of which
origin; a refused one is logged with the reason and the previous model stays. A request's
object_name and since narrow that request only: its refresh trains on every event of the material.

Names are relative, resolved in the node's namespace (`-r __ns:=/cell1`: /cell1/slip_events,
/cell1/friction_model, /cell1/train_friction_model); /diagnostics is global, by ROS convention.
The parameters are TrainerSettings (tray_transport.ros.parameters): the training settings and
max_pending_events are settable at run time (read per request, per event), data_dir and the
timer periods are read-only.

What it logs goes to /diagnostics (diagnostic_msgs/DiagnosticArray) every `report_period`:
events logged since start and in the log, refused, duplicates, waiting for a retry, dropped,
failed writes and the last write error; online refreshes published and refused, the last
one's outcome, and whether one is running (`refreshing`). The status is ERROR while the log
cannot be written (events wait or were dropped since the last report), WARN when events or a
refresh were refused since the last report, OK otherwise.
"""

from __future__ import annotations

import dataclasses
import math
import re
import threading
from collections import deque
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from tray_transport_interfaces.msg import FrictionModel as FrictionModelMsg
from tray_transport_interfaces.msg import SlipEvent
from tray_transport_interfaces.srv import TrainFrictionModel

from tray_transport.learning.alpha_model import (
    MAX_VALIDATION_RMSE,
    DegenerateData,
    TrainedAlpha,
    UnfitModel,
    check_fit,
    load_alpha,
)
from tray_transport.learning.event_log import REHEARSED, LoggedSlip, SlipLog, check_slip, slip_identity
from tray_transport.learning.online_refresh import RefreshOutcome, RefreshSettings, RefreshTracker, refresh
from tray_transport.learning.safe_alpha import (
    EXTRAPOLATIONS,
    SPEED_LIMIT,
    SafeAlphaSettings,
    TooFewOnsets,
    UnsafeModel,
)
from tray_transport.learning.training import (
    ALL_ORIGINS,
    MAX_EVIDENCE_ALPHA,
    TRAIN_ON,
    FitSettings,
    fit_model,
    matches,
    origins_of,
    select_events,
)
from tray_transport.model.robot import TrayRobot
from tray_transport.physics.friction import SIM_TRUTH_NAME, STANDARD_GRAVITY
from tray_transport.physics.tray_motion import specific_force_split
from tray_transport.ros.conversions import time_to_nanoseconds
from tray_transport.ros.parameters import FIXED_AT_START, SettingsParameters, setting
from tray_transport.ros.qos import SLIP_EVENTS_TOPIC, slip_events_subscriber_qos
from tray_transport.ros.runner import run_node

RESERVED_NAMES = ("none", "coulomb", "learned", SIM_TRUTH_NAME)  # SIM_TRUTH_NAME: the simulator's own law
_VERSIONED = re.compile(r"^(?P<name>.+)_v(?P<version>\d+)\.pt$")
# Counted since start, on /diagnostics: the log's, then the online refresh's
COUNTS = ("events_logged", "events_refused", "duplicates", "events_dropped", "failed_writes")
COUNTS += ("online_refreshes", "refreshes_refused")
_MODEL_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")  # a file name on any file system


@dataclasses.dataclass
class TrainerSettings:
    """trainer's parameters (config/trainer.yaml overrides the defaults)."""

    data_dir: str = setting(
        "~/.ros/tray_transport",
        "Event log (slip_events.jsonl) and models (models/<name>_v<N>.pt) live here ('~' is expanded)",
        read_only=f"{FIXED_AT_START} (the log is read and the models are republished)",
    )
    min_samples: int = setting(5, "Fewest slip events a model is trained on", low=2, high=1_000_000)
    epochs: int = setting(1500, "Training epochs (full batch)", low=1, high=1_000_000)
    seed: int = setting(0, "Training seed (split, initialisation, dropout)", low=0, high=2**31 - 1)
    max_validation_rmse: float = setting(
        MAX_VALIDATION_RMSE, "No model validating worse (RMSE of alpha) is published", low=0.0, high=1.0
    )
    safe_extrapolation: str = setting(
        SPEED_LIMIT,
        "What the published alpha does beyond the fastest heard slip: 'speed_limit' (falls to its floor over "
        "safe_speed_margin, so the planner stays within the trained speeds plus that margin) or 'power' (a "
        "falling power-law lower confidence bound)",
    )
    safe_speed_margin: float = setting(
        0.1,
        "speed_limit: how far beyond the trained speeds the published alpha falls to its floor",
        unit="m/s",
        low=0.01,
        high=2.0,
    )
    train_on: str = setting(
        ALL_ORIGINS,
        "Which logged slip events models are trained on (by request and by online refresh): 'all', 'collection' "
        "(heard against an object-free rehearsal of the trajectory) or 'operation' (heard against the motion "
        "model, the cell's own transports)",
    )
    online_refresh: bool = setting(
        False,
        "Retrain the latest model of each name this trainer published, warm-started, once refresh_after_events "
        "new slip events of its material are logged (learning.online_refresh), and publish it if it passes",
    )
    refresh_after_events: int = setting(
        10, "online_refresh: new slip events of a model's material that make it due", low=1, high=1_000_000
    )
    refresh_epochs: int = setting(300, "online_refresh: epochs of the warm-started training", low=1, high=1_000_000)
    max_pending_events: int = setting(
        10000, "Slip events held in memory while the log cannot be written; more are dropped", low=1, high=10_000_000
    )
    retry_period: float = setting(
        1.0,
        "Time between tries to write the events waiting for the log",
        unit="s",
        low=0.01,
        high=3600.0,
        read_only=f"{FIXED_AT_START} (the timer is made)",
    )
    report_period: float = setting(
        1.0,
        "Time between diagnostics reports",
        unit="s",
        low=0.01,
        high=3600.0,
        read_only=f"{FIXED_AT_START} (the timer is made)",
    )

    def __post_init__(self):
        if self.safe_extrapolation not in EXTRAPOLATIONS:
            raise ValueError(f"safe_extrapolation must be one of {EXTRAPOLATIONS}, got {self.safe_extrapolation!r}")
        if self.train_on not in TRAIN_ON:
            raise ValueError(f"train_on must be one of {TRAIN_ON}, got {self.train_on!r}")

    def safe_alpha(self) -> SafeAlphaSettings:
        """How the published alpha is made safe (learning.safe_alpha)."""
        return SafeAlphaSettings(
            extrapolation=self.safe_extrapolation, speed_margin=self.safe_speed_margin, min_onsets=self.min_samples
        )

    def fit(self) -> FitSettings:
        """How a requested model is fitted and checked (learning.training)."""
        return FitSettings(
            epochs=self.epochs,
            seed=self.seed,
            min_samples=self.min_samples,
            max_validation_rmse=self.max_validation_rmse,
            safe=self.safe_alpha(),
        )

    def refresh(self) -> RefreshSettings:
        """When and how a model is refreshed online (learning.online_refresh)."""
        return RefreshSettings(
            refresh_after_events=self.refresh_after_events,
            epochs=self.refresh_epochs,
            origins=origins_of(self.train_on),
            fit=self.fit(),
        )


class TrainerNode(Node):
    def __init__(self):
        super().__init__("trainer")
        self.parameters = SettingsParameters(self, TrainerSettings)
        settings = self.parameters.settings
        data_dir = Path(settings.data_dir).expanduser()
        self.log_path = data_dir / "slip_events.jsonl"
        self.models_dir = data_dir / "models"
        self.log = SlipLog(self.log_path)
        self._robot = TrayRobot()  # the tray's normal at an event's joint state
        events, torn = SlipLog.read(self.log_path)
        # What the log holds or will hold (the events waiting in _pending): the detector's
        # transient-local history sends a restarted trainer every event it still keeps, logged or
        # not. Only _on_slip and _write_pending change them, and they (with _report) run in the
        # node's default (mutually exclusive) callback group: one at a time.
        self._known = {slip_identity(e) for e in events}
        self._pending: deque[LoggedSlip] = deque()
        self._write_error = ""  # of the last append, "" once an append succeeds
        self._counts = dict.fromkeys(COUNTS, 0)
        self._counts_reported = dict(self._counts)
        self._events_in_log = len(events)
        # One training at a time, requested or online: each takes its version from the saved files and
        # saves it under this lock. Online refreshes run in a thread of their own, one at a time.
        self._training = threading.Lock()
        self._refreshes = RefreshTracker()  # the latest model published under each name
        self._refreshing = threading.Event()
        self._last_refresh = ""
        try:
            self.models_dir.mkdir(parents=True, exist_ok=True)
        except OSError as error:  # a read-only disk, say: training answers why it cannot save
            self.get_logger().error(f"cannot make {self.models_dir}: {error}")

        latched = QoSProfile(
            depth=50, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
        )
        self._model_pub = self.create_publisher(FrictionModelMsg, "friction_model", latched)
        # /diagnostics is global by ROS convention (diagnostic_aggregator reads it); statuses carry the node's name.
        self._diagnostics = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        # Keep-all (a burst waits in the queue), transient local (the events missed while down).
        self.create_subscription(SlipEvent, SLIP_EVENTS_TOPIC, self._on_slip, slip_events_subscriber_qos())
        self.create_timer(settings.retry_period, self._retry)
        self.create_timer(settings.report_period, self._report)
        self.create_service(
            TrainFrictionModel, "train_friction_model", self._on_train, callback_group=MutuallyExclusiveCallbackGroup()
        )
        republished = self._republish_saved_models(events)
        self.get_logger().info(
            f"trainer up: {len(events)} slip events in {self.log_path}"
            + (f" ({torn} torn lines skipped)" if torn else "")
            + f", {republished} saved models republished"
        )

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
            background=msg.background or REHEARSED,  # a detector that names none scores against rehearsals
            confidence=msg.confidence,
            **self._specific_force(msg),
        )
        try:
            check_slip(event)
        except ValueError as error:
            self._counts["events_refused"] += 1
            self.get_logger().warning(
                f"not logging a slip event of {msg.object_name[:40]!r}: {error} "
                f"({self._counts['events_refused']} refused since start)",
                throttle_duration_sec=2.0,
            )
            return
        identity = slip_identity(event)
        if identity in self._known:
            self._counts["duplicates"] += 1
            self.get_logger().info(
                f"{self._counts['duplicates']} slip events already in the log not logged again",
                throttle_duration_sec=5.0,
            )
            return
        if len(self._pending) >= self.parameters.settings.max_pending_events:
            self._counts["events_dropped"] += 1
            self.get_logger().error(
                f"dropped a slip event: {len(self._pending)} are waiting for the log already "
                f"({self._counts['events_dropped']} dropped since start)",
                throttle_duration_sec=2.0,
            )
            return
        self._pending.append(event)
        self._known.add(identity)
        if not self._write_error:  # while the log fails, the retry timer tries it, not each event
            self._write_pending()

    def _specific_force(self, msg: SlipEvent) -> dict[str, float | None]:
        """normal_force and tangential_force (m/s^2) of the event's tray acceleration (`base`) at its joint
        state, the tray's normal from the arm's kinematics; None where the event has no usable joint state."""
        names, positions = list(msg.joint_state.name), list(msg.joint_state.position)
        missing: dict[str, float | None] = {"normal_force": None, "tangential_force": None}
        if len(names) != len(positions) or not set(self._robot.joint_names) <= set(names):
            return missing
        q = np.array([positions[names.index(name)] for name in self._robot.joint_names], dtype=float)
        a = msg.tray_linear_acceleration
        acceleration = np.array([a.x, a.y, a.z], dtype=float)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(acceleration))):
            return missing
        normal, tangential = specific_force_split(self._robot.tray_normal(q, "base"), acceleration, STANDARD_GRAVITY)
        return {"normal_force": normal, "tangential_force": tangential}

    def _write_pending(self) -> None:
        """Append the waiting events, oldest first, until one fails (it stays first in line)."""
        while self._pending:
            try:
                self.log.append(self._pending[0])
            except OSError as error:
                self._counts["failed_writes"] += 1
                self._write_error = str(error)
                self.get_logger().error(
                    f"cannot write the slip event log: {error}; {len(self._pending)} events wait for a retry",
                    throttle_duration_sec=5.0,
                )
                return
            self._observe(self._pending.popleft())
            self._counts["events_logged"] += 1
            self._events_in_log += 1
        if self._write_error:
            self._write_error = ""
            self.get_logger().info(f"the slip event log takes writes again ({self._events_in_log} events in it)")

    def _observe(self, event: LoggedSlip) -> None:
        """Count a logged event towards the online refresh, and start a due one."""
        settings = self.parameters.settings
        self._refreshes.observe(event, settings.refresh_after_events, origins_of(settings.train_on))
        self._start_due_refresh()

    def _start_due_refresh(self) -> None:
        """Start the refresh of the first model due when online_refresh is on and no refresh is running.
        Called for every logged event and every `retry_period`: a model made due while the refresh was
        off (switched on later) or while another ran starts without waiting for another event."""
        settings = self.parameters.settings
        if not settings.online_refresh or self._refreshing.is_set():
            return
        due = self._refreshes.due(settings.refresh_after_events)
        if due:
            self._refreshing.set()
            self._refreshes.attempt(due[0])
            threading.Thread(target=self._refresh, args=(due[0],), name="online refresh", daemon=True).start()

    def _refresh(self, name: str) -> None:
        """The online refresh of model `name` (learning.online_refresh), in its own thread."""
        try:
            with self._training:
                current = self._refreshes.current(name)
                events, _ = SlipLog.read(self.log_path)
                version = self._next_version(name)
                result = refresh(current, events, version, self.parameters.settings.refresh(), str(self.log_path))
                previous = f"'{name}' v{current.trained.info.version}"
                if result.outcome is RefreshOutcome.REFRESHED:
                    try:
                        path = result.model.save(self.models_dir / f"{name}_v{version}.pt")
                    except OSError as error:
                        self._refused(f"online refresh of {previous}: cannot save the model: {error}")
                        return
                    self._model_pub.publish(self._message(result.model, path))
                    self._refreshes.adopt(result.model, len(events))
                    self._counts["online_refreshes"] += 1
                    self._last_refresh = f"'{name}' v{version}: {result.reason}"
                    self.get_logger().info(f"model {self._last_refresh}")
                elif result.refused:
                    self._refused(f"online refresh of {previous} {result.outcome.value}: {result.reason}")
        except Exception as error:  # a refresh never takes the node down
            self._refused(f"online refresh of '{name}' failed: {error!r}")
        finally:
            self._refreshing.clear()

    def _refused(self, reason: str) -> None:
        self._counts["refreshes_refused"] += 1
        self._last_refresh = reason
        self.get_logger().warn(f"{reason}; the previous model stays in force")

    def _retry(self) -> None:
        if self._pending:
            self._write_pending()
        self._start_due_refresh()

    def _report(self) -> None:
        counts = dict(self._counts)
        new = {key: counts[key] - self._counts_reported[key] for key in counts}
        self._counts_reported = counts
        status = DiagnosticStatus(name=f"{self.get_name()}: slip event log", hardware_id=str(self.log_path))
        if self._write_error or new["events_dropped"]:
            status.level = DiagnosticStatus.ERROR
            status.message = (
                f"cannot write the log: {self._write_error or 'recovered'}; {len(self._pending)} events wait"
                + (f", {new['events_dropped']} dropped" if new["events_dropped"] else "")
            )
        elif new["events_refused"]:
            status.level, status.message = DiagnosticStatus.WARN, f"{new['events_refused']} slip events refused"
        elif new["refreshes_refused"]:
            status.level, status.message = DiagnosticStatus.WARN, self._last_refresh
        else:
            status.level, status.message = DiagnosticStatus.OK, "logging"
        values = dict(
            counts,
            events_in_log=self._events_in_log,
            events_waiting=len(self._pending),
            last_write_error=self._write_error,
            last_refresh=self._last_refresh,
            refreshing=self._refreshing.is_set(),
        )
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        report = DiagnosticArray(status=[status])
        report.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics.publish(report)

    def _saved(self) -> dict[str, list[tuple[int, Path]]]:
        saved: dict[str, list[tuple[int, Path]]] = {}
        for path in self.models_dir.glob("*.pt"):
            match = _VERSIONED.match(path.name)
            if match and match["name"] not in RESERVED_NAMES:  # a file dropped under a reserved name is no model
                saved.setdefault(match["name"], []).append((int(match["version"]), path))
        return {name: sorted(items) for name, items in saved.items()}

    def _next_version(self, name: str) -> int:
        previous = self._saved().get(name, [])
        return previous[-1][0] + 1 if previous else 1

    def _republish_saved_models(self, events: list[LoggedSlip]) -> int:
        """Publish the newest readable version of every saved model, and track it for the online refresh
        (its new events: those logged after it was trained; all of the log's for a model that does not say)."""
        count = 0
        origins = origins_of(self.parameters.settings.train_on)
        for versions in self._saved().values():
            for _version, path in reversed(versions):  # newest readable version of each name
                try:
                    trained = load_alpha(path)
                    check_fit(trained, self.parameters.settings.max_validation_rmse)
                    self._model_pub.publish(self._message(trained, path))
                    count += 1
                    known = trained.info.events_in_log
                    start = known if known is not None and known <= len(events) else len(events)
                    new = sum(matches(e, trained.info.material, origins) for e in events[start:])
                    self._refreshes.adopt(trained, start, new)
                    break
                except ValueError as error:  # UnfitModel too
                    self.get_logger().warn(f"skipping saved model {path}: {error}")
        return count

    def _message(self, trained: TrainedAlpha, path: Path) -> FrictionModelMsg:
        info = trained.info
        speeds, alphas = trained.exported().curve()
        msg = FrictionModelMsg(
            name=info.name,
            version=info.version,
            material=info.material,
            mu_s=info.mu_s,
            speeds=speeds.tolist(),
            alphas=alphas.tolist(),
            weights_path=str(path.resolve()),
            num_training_samples=info.num_samples,
            validation_error=info.validation_rmse,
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
        settings = self.parameters.settings  # as of this request
        with self._training:
            events, _ = SlipLog.read(self.log_path)
            selection = select_events(
                events,
                request.material,
                request.mu_s,
                object_name=request.object_name,
                since_ns=time_to_nanoseconds(request.since),
                origins=origins_of(settings.train_on),
            )
            chosen, version = selection.events, self._next_version(request.name)
            try:
                trained, safe = fit_model(
                    selection,
                    name=request.name,
                    material=request.material,
                    mu_s=request.mu_s,
                    version=version,
                    provenance=f"{selection.describe()} of {len(events)} in {self.log_path}",
                    settings=settings.fit(),
                    events_in_log=len(events),
                )
            except DegenerateData as error:
                vacuous = selection.vacuous
                left_out = f", {vacuous} more with alpha above {MAX_EVIDENCE_ALPHA} left out" if vacuous else ""
                return refuse(f"{error} (selected {len(chosen)} of {len(events)} logged events{left_out})")
            except UnfitModel as error:
                return refuse(
                    f"the model is not published: {error} (trained on {len(chosen)} events with mu_s {request.mu_s})"
                )
            except (TooFewOnsets, UnsafeModel) as error:
                return refuse(f"the model is not published: {error} (its safe alpha, from {len(chosen)} events)")
            try:
                path = trained.save(self.models_dir / f"{request.name}_v{version}.pt")
            except OSError as error:
                return refuse(f"cannot save the model: {error}")
            response.model = self._message(trained, path)
            self._model_pub.publish(response.model)
            self._refreshes.adopt(trained, len(events))
        response.success = True
        response.message = (
            f"model '{request.name}' v{version} from {len(chosen)} events: validation RMSE "
            f"{trained.info.validation_rmse:.4f}, "
            f"alpha {min(response.model.alphas):.3f}-{max(response.model.alphas):.3f}, safe alpha trained to "
            f"{safe.speed_range[1]:.2f} m/s ({settings.safe_extrapolation} beyond)"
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
