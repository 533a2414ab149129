"""`tray-transport collect`: run the data-collection grid through the driver interface.

For every execution of the grid (tray_transport.data.collection.CollectionGrid, in its order) the
collector puts the tray in the right state (on the mock driver through /mock/set_objects and
/mock/reset_objects, on a real robot by asking the operator), sends the Ruckig line move (or, for
the grid's arcs, the planner's transport at a constant friction scale, planned here once per level
and direction: tray_transport.planning.collection_arcs) through the controller's FollowJointTrajectory
action, which answers a refusal, announces it to the slip detector on `<detector>/executions` (the
action publishes it nowhere), and records, from just before the start to `settle_time` after the
end, the microphone's AudioChunks, /joint_states, the trajectory (under the controller's topic
name), TF, the robot description, the markers, /slip_events and the mock's truth into a rosbag2
bag of its own (`<out>/bags/<id>`, mcap, complete once closed, wall-clock log times:
tray_transport.ros.cell_recorder). The moves between executions go through the action too.
A line per execution then goes to `<out>/manifest.jsonl` (fsynced): the setting, what was heard on
/slip_events and, on the mock, the ground truth.

Resuming: executions in the manifest are skipped, a half-written bag is discarded, so a crash
loses at most the execution in flight. The slip detector keeps its calibration executions on
disk, so an interrupted calibration block goes on where it stopped; a block's last execution
is written to the manifest only once the detector has built the block's references, so a crash
between the two runs that execution again and builds them on resume.

With a slip detector running (`detector` set), each setting's object-free executions run
inside its calibration (/slip_detector/calibrate) and the detector is told the object on the
tray (its object_name, material and mu_s parameters) before each object block.
"""

from __future__ import annotations

import dataclasses
import shutil
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory
from tray_transport_interfaces.msg import ObjectTruth, SlipEvent
from tray_transport_interfaces.srv import SetObjects

from tray_transport.data.collection import ARC, LINE, CollectionGrid, GridExecution, line_joint_trajectory
from tray_transport.data.jsonl import JsonLinesLog
from tray_transport.model.robot import TrayRobot, level_tray_pose
from tray_transport.model.trajectory import JointTrajectoryData
from tray_transport.planning.collection_arcs import constant_alpha_arc
from tray_transport.planning.time_search import TransportPlanner
from tray_transport.ros.cell_recorder import TRAJECTORY_TOPIC, CellRecorder
from tray_transport.ros.conversions import (
    time_to_nanoseconds,
    trajectory_to_msg,
    transport_object_to_msg,
)
from tray_transport.ros.driver_client import (
    DriverClient,
    call_service,
    get_node_parameter,
    set_node_parameters,
    wait_until,
)
from tray_transport.ros.transport_client import FOLLOW_JOINT_TRAJECTORY

REPOSITION_SPEED = 0.5  # rad/s of the farthest joint, for the unrecorded moves to a line's start
GOAL_ATTEMPTS = (
    3  # a refused goal is resent with twice the lead (DriverClient.send_goal_ahead): late on a loaded machine
)
HEARING_GRACE = 2.0  # s the detector may lag the simulation before a slid execution counts as unheard


class GridCollector:
    """Runs a CollectionGrid on the driver behind `node`, recording each execution (see module doc).

    `client`: the node's DriverClient if it has one already (keep_history=False), so that the
    joint states are received once; `recorder`: the node's CellRecorder on that client, if it has one.
    """

    def __init__(
        self,
        node: Node,
        grid: CollectionGrid,
        out_dir,
        robot: TrayRobot | None = None,
        audio_topic: str = "audio/contact_mic",
        mock: bool = True,
        detector: str | None = "slip_detector",
        driver: str = "mock_ur5e_driver",
        progress: Callable[[str], None] = print,
        ask: Callable[[str], object] = input,
        client: DriverClient | None = None,
        recorder: CellRecorder | None = None,
    ):
        self.node, self.grid, self.robot = node, grid, robot or TrayRobot()
        self.out_dir = Path(out_dir)
        self.mock, self.detector, self.driver_name = mock, detector, driver
        self.progress, self.ask = progress, ask
        # Moves through the controller's FollowJointTrajectory (a refused one raises ExecutionRefused).
        self.client = client or DriverClient(
            node, keep_history=False, follow_joint_trajectory=FOLLOW_JOINT_TRAJECTORY, goal_attempts=GOAL_ATTEMPTS
        )
        self._lock = threading.Lock()
        self._heard: list[SlipEvent] = []
        self._hearing = False  # from an execution's start until its events are collected: heard and truth are kept
        self._truth_onsets: list[SlipEvent] = []
        self._truth: ObjectTruth | None = None
        self._trajectories: dict[tuple, JointTrajectoryData] = {}
        self._planner: TransportPlanner | None = None  # for the grid's arcs, made at the first arc
        self._last_summary = ""
        # Everything the cell streams during an execution, into its bag (the node's if it has one).
        self.recorder = recorder or CellRecorder(node, self.client, audio_topic, mock=mock)
        self.audio_topic = self.recorder.audio_topic
        self.trajectory_topic = node.resolve_topic_name(TRAJECTORY_TOPIC)
        self._detector_heard: dict[str, str] = {}  # the detector's latest /diagnostics values
        reliable = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
        # Each execution is announced to the detector, which cannot see a FollowJointTrajectory goal.
        self._announce = (
            node.create_publisher(JointTrajectory, f"{detector}/executions", reliable) if detector else None
        )
        node.create_subscription(SlipEvent, "slip_events", self._during(self._heard), reliable)
        if detector:
            node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 10)  # global, by convention
        if mock:
            node.create_subscription(SlipEvent, "mock/slip_onsets", self._during(self._truth_onsets), reliable)
            node.create_subscription(ObjectTruth, "mock/object_truth", self._on_truth, reliable)

    # Streams ----------------------------------------------------------------------------------
    def _during(self, sink: list):
        def keep(msg) -> None:
            with self._lock:
                if self._hearing:
                    sink.append(msg)

        return keep

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name.startswith(f"{self.detector}:"):
                with self._lock:
                    self._detector_heard = {kv.key: kv.value for kv in status.values}

    def _on_truth(self, msg: ObjectTruth) -> None:
        with self._lock:
            self._truth = msg

    # The grid -----------------------------------------------------------------------------------
    def run(self) -> dict:
        """Run every execution not yet in the manifest; returns counts and wall time."""
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self._check_same_grid()
        if self.mock and get_node_parameter(self.node, self.driver_name, "reject_friction_violations"):
            # Collection makes objects slide on purpose; the mock driver's friction check is read-only.
            raise RuntimeError(
                f"{self.driver_name} refuses motions that slide objects: start it with "
                "reject_friction_violations:=false to collect slip data"
            )
        manifest_path = self.out_dir / "manifest.jsonl"
        done = {record["id"] for record in JsonLinesLog.read(manifest_path)[0]}
        (self.out_dir / "bags").mkdir(exist_ok=True)
        for partial in (self.out_dir / "bags").glob("*.partial"):
            shutil.rmtree(partial)  # the execution in flight when the last run died
        manifest = JsonLinesLog(manifest_path)
        executions = self.grid.executions()
        pending = [e for e in executions if e.id not in done]
        self.progress(f"{len(executions)} executions in the grid, {len(done)} already recorded, {len(pending)} to run")
        self.client.wait_for_joint_state(timeout=30.0)
        if not self.recorder.audio_arrived.wait(timeout=30.0):
            raise TimeoutError(
                f"no audio on {self.audio_topic} within 30 s: is the microphone (mic_capture_node) running?"
            )
        if self.detector:
            self._wait_for_detector()
        started, ran = time.monotonic(), 0
        try:
            for block in _blocks(executions):
                todo = [e for e in block if e.id not in done]
                if not todo:
                    continue
                self._move_to(self._line_start(todo[0]))  # before a calibration starts: this move is not one to learn
                self._prepare_block(block[0])
                for execution in todo:
                    record = self._execute(execution)
                    if execution is todo[-1] and block[0].purpose == "calibration" and self.detector:
                        # Before the block's last record: a run that dies before the references are
                        # built has that execution to run again on resume, and builds them then.
                        self._finish_calibration()
                    manifest.append(record)
                    ran += 1
                    elapsed = time.monotonic() - started
                    self.progress(
                        f"[{len(done) + ran}/{len(executions)}] {execution.id}: {self._last_summary} "
                        f"(eta {elapsed / ran * (len(pending) - ran):.0f} s)"
                    )
        finally:
            manifest.close()
        return {"executions": len(executions), "ran": ran, "wall_time_s": time.monotonic() - started}

    def _finish_calibration(self) -> None:
        """The detector builds the references of the calibration block just run (and of any
        executions kept from an interrupted one)."""
        answer = call_service(self.node, SetBool, f"{self.detector}/calibrate", SetBool.Request(data=False))
        # A trajectory left uncalibrated (audio lost under load, say) is still recorded; only the
        # detector will not listen to it.
        self.progress(("detector calibrated: " if answer.success else "CALIBRATION INCOMPLETE: ") + answer.message)

    def _wait_for_detector(self, timeout: float = 30.0) -> None:
        """Until the detector subscribes to the trajectories and reports (/diagnostics) that it
        takes joint states and hears the microphone: a trajectory it gets before its first joint
        state is ignored, and a calibration execution lost that way leaves its trajectory
        uncalibrated."""
        deadline = time.monotonic() + timeout
        while not (self.node.count_subscribers(self.trajectory_topic) >= 2 and self._detector_hears()):
            if time.monotonic() > deadline:
                raise TimeoutError(
                    f"the slip detector '{self.detector}' does not subscribe to the trajectories, or reports "
                    f"no joint states or no audio: {self._detector_heard or 'no report on /diagnostics'}"
                )
            time.sleep(0.05)

    def _detector_hears(self) -> bool:
        with self._lock:
            heard = self._detector_heard
        return bool(heard) and int(heard["joint_states"]) > 0 and float(heard["audio_age_s"]) < 1.0

    def _check_same_grid(self) -> None:
        saved = self.out_dir / "grid.yaml"
        mine = yaml.safe_dump(dataclasses.asdict(self.grid), sort_keys=True)
        if saved.exists() and saved.read_text(encoding="utf-8") != mine:
            raise ValueError(f"{self.out_dir} holds a collection of another grid ({saved}); use a new output folder")
        saved.write_text(mine, encoding="utf-8")

    def _prepare_block(self, first: GridExecution) -> None:
        """Tray and detector for a block of executions of one setting, purpose and object."""
        obj = first.object
        if self.mock:
            request = SetObjects.Request(objects=[transport_object_to_msg(obj)] if obj else [])
            answer = call_service(self.node, SetObjects, "mock/set_objects", request)
            if not answer.success:
                raise RuntimeError(f"the mock driver refused the objects: {answer.message}")
        else:
            self.ask(f"{'Place ' + obj.name + ' at the tray centre' if obj else 'Clear the tray'}, then press Enter: ")
        if not self.detector:
            return
        if obj is not None:
            set_node_parameters(
                self.node, self.detector, {"object_name": obj.name, "material": obj.material, "mu_s": float(obj.mu_s)}
            )
        if first.purpose == "calibration":
            call_service(self.node, SetBool, f"{self.detector}/calibrate", SetBool.Request(data=True))

    def _trajectory(self, execution: GridExecution, q_now: np.ndarray) -> JointTrajectoryData:
        key = (execution.setting, execution.direction)
        if key in self._trajectories:  # the same points every time: the detector knows it by them
            return self._trajectories[key]
        if execution.kind == ARC:  # planned here, once per level and direction (seconds each)
            if self._planner is None:
                self._planner = TransportPlanner(self.robot)
            goal = self.grid.endpoints(execution.direction, ARC)[1]
            reference = self.grid.arcs.reference(execution.level)
            self._trajectories[key] = constant_alpha_arc(self._planner, q_now, goal, reference)
        else:
            self._trajectories[key] = line_joint_trajectory(
                self.robot, self.grid.profile(execution), q_now, self.grid.yaw
            )
        return self._trajectories[key]

    def _move_to(self, q_target: np.ndarray) -> None:
        """An unrecorded, slow move to q_target (rad), if the arm is not there already."""
        self.client.move_to(q_target, REPOSITION_SPEED, start_in=self.grid.start_delay, settle=self.grid.settle_time)

    def _wait_for_announcement_subscriber(self, timeout: float = 30.0) -> None:
        """Until the detector listens to the announced executions (discovery may lag its start)."""
        deadline = time.monotonic() + timeout
        while self._announce.get_subscription_count() == 0:
            if time.monotonic() > deadline:
                raise TimeoutError(f"the slip detector does not listen to {self._announce.topic_name}")
            time.sleep(0.05)

    def _line_start(self, execution: GridExecution) -> np.ndarray:
        """Joint positions (rad) of the tray at the start of the execution's line, nearest the arm's."""
        start_position = self.grid.endpoints(execution.direction, execution.kind)[0]
        yaw = self.grid.yaw if execution.kind == LINE else 0.0
        return self.robot.ik_tray_nearest(level_tray_pose(start_position, yaw), seed=self.client.wait_for_joint_state())

    def _execute(self, execution: GridExecution) -> dict:
        wall_start = time.monotonic()
        q_line = self._line_start(execution)
        trajectory = self._trajectory(execution, q_line)
        self._move_to(q_line)
        if self.mock and execution.object is not None:
            call_service(self.node, Trigger, "mock/reset_objects", Trigger.Request())
        elif execution.object is not None and execution.repetition + (execution.direction == "back") > 0:
            self.ask(f"Put {execution.object.name} back at the tray centre, then press Enter: ")
        bag_path = self.out_dir / "bags" / execution.id
        self.recorder.start(bag_path)
        with self._lock:
            self._heard.clear()
            self._truth_onsets.clear()
            self._hearing = True
        msg = trajectory_to_msg(trajectory)
        if self._announce is not None:
            self._wait_for_announcement_subscriber()
        start_ns = self.client.send_goal_ahead(msg, self.grid.start_delay)  # ExecutionRefused: rejected
        goal = self.client.last_goal
        if self._announce is not None:
            self._announce.publish(msg)
        self.recorder.write(TRAJECTORY_TOPIC, msg)
        end_ns = start_ns + int((trajectory.duration + self.grid.settle_time) * 1e9)
        wait_until(self.node, end_ns)
        self.client.wait_for_result(goal)  # ExecutionRefused unless it ran to its end
        self.recorder.stop()
        with self._lock:
            onsets, truth = list(self._truth_onsets), self._truth
        heard = self._events_heard(start_ns, end_ns, wait=self.mock and bool(onsets))

        def since_start(stamp) -> float:
            return (time_to_nanoseconds(stamp) - start_ns) * 1e-9

        record = {
            "id": execution.id,
            "acceleration_limit": execution.acceleration_limit,
            "jerk_limit": execution.jerk_limit,
            "kind": execution.kind,
            "level": execution.level,
            "direction": execution.direction,
            "purpose": execution.purpose,
            "repetition": execution.repetition,
            "object": dataclasses.asdict(execution.object) if execution.object else None,
            "start_ns": start_ns,
            "duration_s": trajectory.duration,
            "bag": str(bag_path.relative_to(self.out_dir)),
            "heard": [
                {
                    "onset_s": since_start(e.onset_time),
                    "speed": e.speed,
                    "acceleration": e.acceleration,
                    "alpha": e.alpha,
                    "score": e.score,
                }
                for e in heard
            ],
            "truth_onsets_s": [since_start(e.onset_time) for e in onsets] if self.mock else None,
            "displacement_mm": list(truth.displacement_mm) if (self.mock and truth is not None) else None,
            "fell_off": [bool(f) for f in truth.fell_off] if (self.mock and truth is not None) else None,
            "wall_s": time.monotonic() - wall_start,
        }
        self._last_summary = (f"heard at {record['heard'][0]['onset_s']:.3f} s" if heard else "nothing heard") + (
            "" if not self.mock else f", slid at {record['truth_onsets_s'][0]:.3f} s" if onsets else ", no slip"
        )
        return record

    def _events_heard(self, start_ns: int, end_ns: int, wait: bool) -> list[SlipEvent]:
        """The detector's events with onsets in [start_ns, end_ns] (ROS time).

        With `wait` (the simulator says the object slid), up to HEARING_GRACE s for the first:
        in fast mode the simulation can run ahead of the detector, whose event then arrives
        after the execution's end.
        """
        deadline = time.monotonic() + (HEARING_GRACE if wait else 0.0)
        while True:
            with self._lock:
                heard = [e for e in self._heard if start_ns <= time_to_nanoseconds(e.onset_time) <= end_ns]
            if heard or time.monotonic() >= deadline:
                break
            time.sleep(0.01)
        with self._lock:
            self._hearing = False
        return heard


def _blocks(executions: list[GridExecution]) -> list[list[GridExecution]]:
    """Consecutive executions of one setting, purpose and object."""
    blocks: list[list[GridExecution]] = []
    for execution in executions:
        key = (execution.setting, execution.purpose, execution.object)
        if blocks and (blocks[-1][0].setting, blocks[-1][0].purpose, blocks[-1][0].object) == key:
            blocks[-1].append(execution)
        else:
            blocks.append([execution])
    return blocks


def collect(
    out_dir,
    grid_path,
    start_mock: bool = False,
    fast: bool = True,
    detector: str | None = "slip_detector",
    audio_topic: str = "audio/contact_mic",
    progress: Callable[[str], None] = print,
) -> dict:
    """`tray-transport collect`: the grid through the running driver, or a mock started here."""
    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    from tray_transport.ros.driver_client import spin_in_background
    from tray_transport.ros.environment import isolated_ros_environment
    from tray_transport.ros.processes import NodeProcesses, start_simulated_workcell

    grid = CollectionGrid.load(grid_path)
    out_dir = Path(out_dir)
    processes = NodeProcesses(out_dir / "logs")
    sim_time = start_mock and fast
    if start_mock:
        env = isolated_ros_environment()
        progress(f"DDS on loopback, domain {env['ROS_DOMAIN_ID']}; node logs in {processes.log_dir}")
        audio_topic = start_simulated_workcell(
            processes, out_dir, fast, detector=bool(detector), driver_parameters={"reject_friction_violations": False}
        )
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)  # Ctrl-C: KeyboardInterrupt, then clean up
    node = rclpy.create_node("tray_transport_collect", parameter_overrides=[Parameter("use_sim_time", value=sim_time)])
    executor, _ = spin_in_background(node)
    try:
        collector = GridCollector(
            node,
            grid,
            out_dir,
            audio_topic=audio_topic,
            mock=start_mock or _mock_running(node),
            detector=detector,
            progress=progress,
        )
        summary = collector.run()
        summary["already_recorded"] = summary["executions"] - summary["ran"]
        progress(f"collected {summary['ran']} executions in {summary['wall_time_s']:.0f} s into {out_dir}")
        return summary
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
        processes.stop_all()


def _mock_running(node: Node) -> bool:
    """Whether the driver on the graph is the mock (it offers mock/set_objects in the node's namespace)."""
    service = node.resolve_service_name("mock/set_objects")
    deadline = time.monotonic() + 3.0
    while time.monotonic() < deadline:
        if any(name == service for name, _ in node.get_service_names_and_types()):
            return True
        time.sleep(0.1)
    return False
