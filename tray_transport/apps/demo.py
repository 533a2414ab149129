"""`tray-transport demo`: the whole workcell loop, and the paper's evaluation, on the simulated workcell.

Starts the suite as separate processes on loopback DDS (mock driver with tray physics and a
synthetic contact microphone, mic_capture_node, slip_detector_node, trainer_node,
planner_node) and runs the paper's protocol (config/demo.yaml) through their topics and
services only:

1. mu_s of every material, by tilting the tray 0.01 rad at a time until the object slides
   (the mock's ground truth says when it does);
2. slip data: the collection grid (`tray-transport collect`) with the PLA cube and the small
   glass, heard live by the detector, logged by the trainer;
3. the Learned-PLA and Learned-Glass models, trained by /train_friction_model with the
   measured mu_s;
4. the transports: every configuration from (0.75, 0.30, 0.20) to (0.15, 0.80, 0.20) m with no
   constraint, Coulomb, Learned-PLA, Learned-Glass and the ablations at the Learned-Glass
   duration (AS-No Constraints, AS-Coulomb) and the Oracle (the mock's own alpha_true, published
   as the model 'sim_truth', with the true mu_s), each planned once by /plan_transport (from the
   arm at the start) and executed `executions` times; displacement and falls from the mock;
   every execution is announced to the slip detector with the objects on the tray, and what it
   heard is set beside the mock's truth (apps/transport_hearing.py, demo_protocol.hearing_summary);
5. the report (tray_transport.apps.demo_protocol.write_report): Markdown and PNG plots.

The mock driver's friction check is off here: the baselines are meant to make objects slide.
Everything goes to `out_dir`: node logs, the collection's bags, a bag of every transport
(`transports/`, named in its record), the trainer's log and models, results.json and the report.
"""

from __future__ import annotations

import functools
import json
import math
import shutil
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger
from tray_transport_interfaces.msg import ObjectTruth
from tray_transport_interfaces.srv import PlanTransport, SetObjects, TrainFrictionModel

from tray_transport.apps.collect import GOAL_ATTEMPTS, GridCollector
from tray_transport.apps.demo_protocol import (
    CAPPED_AT,
    HEARD_AFTER_END_S,
    METHODS,
    ORACLE,
    DemoProtocol,
    against_oracle,
    alpha_against_truth,
    hearing_summary,
    load_average,
    machine_context,
    summarise,
    transport_slid,
    write_report,
)
from tray_transport.apps.online_rounds import (
    OnlineRounds,
    TrainerWatch,
    mean_displacement,
    model_for,
    should_stop,
    summarise_round,
)
from tray_transport.apps.transport_hearing import TransportHearing
from tray_transport.data.collection import CollectionGrid
from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import TrayRobot, level_tray_pose
from tray_transport.physics.tilt import measure_static_friction
from tray_transport.resources import CONFIG_DIR, DEFAULT_COLLECTION_GRID
from tray_transport.ros.cell_recorder import TRAJECTORY_TOPIC, CellRecorder
from tray_transport.ros.conversions import time_to_nanoseconds, transport_object_to_msg
from tray_transport.ros.driver_client import DriverClient, call_service, set_node_parameters, wait_until
from tray_transport.ros.transport_client import FOLLOW_JOINT_TRAJECTORY

START_DELAY = 0.5  # s from sending a trajectory to its start: the driver refuses one that arrives late
SETTLE = 0.2  # s after a motion before the objects are read (then until none slides)
REPOSITION_SPEED = 2.0  # rad/s, peak of the farthest joint on the way back to the start (UR5e: pi)
TILT_MOVE = 0.3  # s per tilt step of the mu_s measurement
TILT_HOLD = 0.2  # s held at each tilt
SLID_MM = 0.1  # displacement that counts as sliding in the tilt test, mm
PLAN_TIMEOUT = 60.0  # s to wait for /plan_transport
STARTUP_WAIT = 20.0  # s a just-started planner may take to receive the trained models and /joint_states
STARTUP_REFUSALS = ("unknown friction_model", "no /joint_states has arrived")  # planner_node's words for those
FAST_STEPS_PER_TICK = 10  # the mock driver's fast-mode rate between plans (config/mock_ur5e_driver.yaml)


class DemoSession:
    """The demo's own node on the running suite: driver interface, the mock's truth, the services,
    and a bag of every transport under `bags_dir` (its name in the transport's record)."""

    def __init__(self, node: Node, robot: TrayRobot, audio_topic: str, bags_dir: Path):
        self.node, self.robot, self.bags_dir = node, robot, Path(bags_dir)
        # Motions through the controller's FollowJointTrajectory: a refused one is reported, not lost.
        self.client = DriverClient(
            node, keep_history=False, follow_joint_trajectory=FOLLOW_JOINT_TRAJECTORY, goal_attempts=GOAL_ATTEMPTS
        )
        self.recorder = CellRecorder(node, self.client, audio_topic, mock=True)
        self._lock = threading.Lock()
        self._truth: ObjectTruth | None = None
        node.create_subscription(
            ObjectTruth,
            "mock/object_truth",
            self._on_truth,
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE),
        )

    @functools.cached_property
    def hearing(self) -> TransportHearing:
        """The demo's ear on its transports, one for the evaluation and the rounds (one latched
        tray_objects publisher): made, and the detector waited for, on first use."""
        hearing = TransportHearing(self.node)
        hearing.wait_for_detector()
        return hearing

    def _on_truth(self, msg: ObjectTruth) -> None:
        with self._lock:
            self._truth = msg

    def truth_after(self, t_ns: int, timeout: float = 10.0) -> ObjectTruth:
        """The first /mock/object_truth stamped at or after t_ns (driver clock)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:
                truth = self._truth
            if truth is not None and time_to_nanoseconds(truth.header.stamp) >= t_ns:
                return truth
            time.sleep(0.005)
        raise TimeoutError("no /mock/object_truth: is the mock driver running with its workcell?")

    def truth_at_rest(self, t_ns: int, limit: float = 2.0) -> ObjectTruth:
        """The first /mock/object_truth after t_ns (driver clock) with no object sliding any more,
        or the one `limit` s later: the displacement is read once the objects have come to rest."""
        step_ns = int(0.05e9)
        for _ in range(int(limit / 0.05)):
            truth = self.truth_after(t_ns)
            if not any(truth.sliding):
                return truth
            t_ns += step_ns
            wait_until(self.node, t_ns)
        return self.truth_after(t_ns)

    def set_objects(self, objects: list[TransportedObject]) -> None:
        answer = call_service(
            self.node,
            SetObjects,
            "mock/set_objects",
            SetObjects.Request(objects=[transport_object_to_msg(o) for o in objects]),
        )
        if not answer.success:
            raise RuntimeError(f"the mock refused the objects: {answer.message}")

    def reset_objects(self) -> None:
        call_service(self.node, Trigger, "mock/reset_objects", Trigger.Request())

    def move_to(self, q_target: np.ndarray, duration: float | None = None) -> int:
        """A minimum-jerk move to q_target (rad); returns its end time (ns, driver clock)."""
        return self.client.move_to(q_target, REPOSITION_SPEED, duration, start_in=START_DELAY)

    def plan(self, request: PlanTransport.Request) -> tuple[PlanTransport.Response, dict]:
        """plan_transport, with the fast-mode driver at real time meanwhile: the plan gets the CPU.

        Returns the answer and the machine_context() of the call that gave it (CPU count, load
        average before and after), which belongs beside its planning_time.
        While the planner has just started (the trained models on /friction_model and the first
        /joint_states are on their way), a refusal for either is asked again, for up to
        STARTUP_WAIT s.
        """
        set_node_parameters(self.node, "mock_ur5e_driver", {"fast_mode_steps_per_tick": 1})
        try:
            deadline = time.monotonic() + STARTUP_WAIT
            while True:
                load_before = load_average()
                answer = call_service(self.node, PlanTransport, "plan_transport", request, timeout=PLAN_TIMEOUT)
                machine = machine_context(load_before)
                starting = any(reason in answer.message for reason in STARTUP_REFUSALS)
                if answer.success or not starting or time.monotonic() > deadline:
                    return answer, machine
                time.sleep(0.2)
        finally:
            set_node_parameters(self.node, "mock_ur5e_driver", {"fast_mode_steps_per_tick": FAST_STEPS_PER_TICK})

    def level_start(self, position) -> np.ndarray:
        return self.robot.ik_tray_nearest(level_tray_pose(position), seed=self.client.wait_for_joint_state())


def measure_mu_s(session: DemoSession, obj: TransportedObject, position, step: float) -> float:
    """The paper's tilt test on the mock: mu_s = tan(theta_min), theta in steps of `step` rad about the
    tray's x axis."""
    q_level = session.level_start(position)
    session.move_to(q_level)
    session.set_objects([obj])
    level_pose = session.robot.tray_pose(q_level)

    def slides_at(theta: float) -> bool:
        tilt = np.eye(4)
        tilt[1:3, 1:3] = [[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]]
        q = session.robot.ik_tray_nearest(level_pose @ tilt, seed=q_level)
        end_ns = session.move_to(q, TILT_MOVE)
        hold_end = end_ns + int(TILT_HOLD * 1e9)
        wait_until(session.node, hold_end)
        truth = session.truth_after(hold_end)
        return bool(truth.slip_count[0] > 0 or truth.displacement_mm[0] > SLID_MM or truth.fell_off[0])

    try:
        return measure_static_friction(slides_at, step)
    finally:
        session.move_to(q_level, 1.0)
        session.set_objects([])


def pose_msg(position) -> PoseStamped:
    pose = PoseStamped()
    pose.header.frame_id = "base"
    pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = (float(x) for x in position)
    pose.pose.orientation.w = 1.0  # tray level: the `tray` frame aligned with `base`
    return pose


def transport_request(
    protocol: DemoProtocol, objects: list[TransportedObject], friction_model: str, duration: float = 0.0
) -> PlanTransport.Request:
    """/plan_transport from the arm where it is to the protocol's goal with `objects`; duration 0: time-optimal."""
    return PlanTransport.Request(
        start_from_current_state=True,
        goal=pose_msg(protocol.goal),
        objects=[transport_object_to_msg(o) for o in objects],
        friction_model=friction_model,
        duration=duration,
    )


def run_transports(
    session: DemoSession, protocol: DemoProtocol, mu_s: dict, progress: Callable[[str], None], failures: list[dict]
) -> list[dict]:
    """Every configuration and method: plan once from the arm at the start, execute `executions` times.

    Every execution is listened to (TransportHearing): the detector is told the true objects and
    the trajectory, and each transport's record gets what it heard ("hearing") beside the
    simulator's truth ("slid", demo_protocol.transport_slid).
    A plan that fails is appended to `failures` and not executed.
    """
    hearing = session.hearing
    q_start = session.level_start(protocol.start)
    transports = []
    for configuration in protocol.configurations:
        true_objects = configuration.objects(protocol.materials[configuration.material], protocol.around_radius)
        believed = configuration.objects(mu_s[configuration.material], protocol.around_radius)
        capped = None
        for method in [CAPPED_AT] + [m for m in METHODS if m != CAPPED_AT]:
            model, is_capped = METHODS[method]
            if is_capped and capped is None:
                failures.append(
                    {
                        "configuration": configuration.name,
                        "method": method,
                        "message": f"no {CAPPED_AT} plan to take the duration from",
                    }
                )
                continue
            session.move_to(q_start)
            objects = true_objects if method == ORACLE else believed
            plan, planning_machine = session.plan(
                transport_request(protocol, objects, model, capped if is_capped else 0.0)
            )
            if not plan.success:  # reported, not executed
                failures.append({"configuration": configuration.name, "method": method, "message": plan.message})
                progress(f"  {configuration.label:16s} {method:14s} planning failed: {plan.message}")
                continue
            if method == CAPPED_AT:
                capped = plan.duration
            session.set_objects(true_objects)
            for execution in range(protocol.executions):
                record = {"configuration": configuration.name, "method": method, "execution": execution}
                transports.append(execute_plan(session, hearing, plan, planning_machine, q_start, true_objects, record))
            last = hearing.settle()
            load = planning_machine["loadavg_1_5_15_at_end"][0]
            progress(
                f"  {configuration.label:16s} {method:14s} {plan.duration:.3f} s (planned in "
                f"{plan.planning_time:.2f} s at load {load:.1f} on {planning_machine['cpus']} CPUs): "
                f"mean displacement {np.mean([np.mean(t['displacement_mm']) for t in last]):.2f} mm, "
                f"{sum(sum(t['fell_off']) for t in last)} fell; slid {sum(t['slid'] for t in last)}, "
                f"heard {sum(t['hearing']['heard'] for t in last)} of {len(last)}"
            )
            session.set_objects([])
            hearing.place([])
    return transports


def execute_plan(
    session: DemoSession,
    hearing: TransportHearing,
    plan: PlanTransport.Response,
    planning_machine: dict,
    q_start: np.ndarray,
    true_objects: list[TransportedObject],
    record: dict,
) -> dict:
    """One execution of `plan` from q_start with `true_objects` on the tray (placed afresh), listened to.

    Returns `record` completed with the plan's duration and planning time, the objects' displacement
    (mm, from the mock once at rest) and falls, whether it slid, and (once `hearing.settle()` has run)
    what the detector heard. ExecutionRefused (refused GOAL_ATTEMPTS times) propagates: the demo stops.
    """
    session.move_to(q_start)
    session.reset_objects()
    hearing.place(true_objects)
    bag = session.bags_dir / transport_bag_name(record)
    session.recorder.start(bag)
    try:
        start_ns = session.client.send_goal_ahead(plan.trajectory, START_DELAY)
        goal = session.client.last_goal
        hearing.announce(plan.trajectory)
        session.recorder.write(TRAJECTORY_TOPIC, plan.trajectory)
        end_ns = start_ns + int(plan.duration * 1e9)
        wait_until(session.node, end_ns + int(SETTLE * 1e9))
        session.client.wait_for_result(goal)
        truth = session.truth_at_rest(end_ns + int(SETTLE * 1e9))
        wait_until(session.node, end_ns + int(HEARD_AFTER_END_S * 1e9))  # its hearing window, arm at rest
    finally:
        session.recorder.stop()
    record.update(
        bag=str(bag.relative_to(session.bags_dir.parent)),
        duration_s=plan.duration,
        planning_time_s=plan.planning_time,
        planning_machine=planning_machine,
        min_friction_margin=plan.min_friction_margin,
        displacement_mm=list(truth.displacement_mm),
        fell_off=[bool(f) for f in truth.fell_off],
    )
    record["slid"] = transport_slid(record)
    hearing.record(record, start_ns, end_ns)
    return record


def transport_bag_name(record: dict) -> str:
    """The bag folder of one transport: '[round<N>_]<configuration>_<method>_<execution>'."""
    prefix = f"round{record['round']}_" if "round" in record else ""
    return f"{prefix}{record['configuration']}_{record['method']}_{record['execution']}"


def run_online_rounds(
    session: DemoSession,
    protocol: DemoProtocol,
    settings: OnlineRounds,
    mu_s: dict,
    oracle: dict,
    progress: Callable[[str], None],
    failures: list[dict],
) -> list[dict]:
    """The loop live (apps/online_rounds): rounds of every configuration, each planned with the latest
    version of its material's learned model, heard, logged and refreshed by the trainer in between.

    Returns one entry per round: its number, per configuration the summary (online_rounds.summarise_round),
    the models in force after it (version and their alpha against the truth), the slip events the
    detector heard in it, its transports, wall time and machine context. A plan that fails is appended
    to `failures` (with the round) and not executed.
    """
    watch = TrainerWatch(session.node)
    set_node_parameters(
        session.node, "trainer", {"online_refresh": True, "refresh_after_events": settings.refresh_after_events}
    )
    # The evaluation's slips (Coulomb's and the unconstrained transports' among them) are logged by now:
    # the models they make due are refreshed before the first round plans.
    watch.wait_until_idle()
    hearing = session.hearing
    q_start = session.level_start(protocol.start)
    rounds: list[dict] = []
    means: list[float] = []
    while True:
        number, started, load = len(rounds) + 1, time.monotonic(), load_average()
        heard_before = hearing.received[0]
        transports = []
        for configuration in protocol.configurations:
            true_objects = configuration.objects(protocol.materials[configuration.material], protocol.around_radius)
            believed = configuration.objects(mu_s[configuration.material], protocol.around_radius)
            model = model_for(configuration.material, protocol.training)
            session.move_to(q_start)
            plan, planning_machine = session.plan(transport_request(protocol, believed, model))
            if not plan.success:
                failures.append({"round": number, "configuration": configuration.name, "message": plan.message})
                progress(f"  round {number} {configuration.label:16s} planning failed: {plan.message}")
                continue
            session.set_objects(true_objects)
            for execution in range(settings.executions):
                record = {
                    "round": number,
                    "configuration": configuration.name,
                    "method": model,
                    "model_version": plan.friction_model_version,
                    "execution": execution,
                }
                transports.append(execute_plan(session, hearing, plan, planning_machine, q_start, true_objects, record))
            hearing.settle()
            session.set_objects([])
            hearing.place([])
        trainer = watch.wait_until_idle()  # the refreshes this round's slips made due
        summary = summarise_round(transports, oracle)
        means.append(mean_displacement(summary) if summary else float("nan"))
        models = {}
        for name, material in protocol.training.items():
            latest = watch.latest(name)
            if latest is not None:
                models[name] = {
                    "version": latest.version,
                    "samples": latest.num_training_samples,
                    "speeds": list(latest.speeds),  # m/s: the published (safe) alpha the planner plans with
                    "alphas": list(latest.alphas),
                    **alpha_against_truth(
                        latest.weights_path, protocol.materials[material], CONFIG_DIR / "mock_ur5e_driver.yaml"
                    ),
                }
        rounds.append(
            {
                "round": number,
                "configurations": summary,
                "mean_displacement_mm": means[-1],
                "models_after": models,
                "slip_events_heard": hearing.received[0] - heard_before,
                "trainer": {k: trainer.get(k) for k in ("online_refreshes", "refreshes_refused", "last_refresh")},
                "transports": transports,
                "wall_time_s": round(time.monotonic() - started, 1),
                "machine": machine_context(load),
            }
        )
        progress(
            f"  round {number}: mean displacement {means[-1]:.3f} mm, "
            f"{sum(c['falls'] for c in summary.values())} fell, duration / oracle "
            + ", ".join(f"{c['duration_ratio']:.3f}" for c in summary.values() if c["duration_ratio"])
            + f"; {rounds[-1]['slip_events_heard']} slip events heard; models after it: "
            + ", ".join(f"{n} v{m['version']}" for n, m in models.items())
        )
        if should_stop(means, settings.rounds, settings.improvement_mm):
            return rounds


def run_demo(out_dir, quick: bool = False, progress: Callable[[str], None] = print) -> dict:
    """The whole protocol; returns the results (also written to out_dir/results.json) and writes the report."""
    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    from tray_transport.ros.driver_client import spin_in_background
    from tray_transport.ros.environment import isolated_ros_environment
    from tray_transport.ros.processes import NodeProcesses, start_simulated_workcell

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    protocol = DemoProtocol.load(CONFIG_DIR / "demo.yaml", quick=quick)
    rounds = OnlineRounds.load(CONFIG_DIR / "demo.yaml", quick=quick)
    grid_path = CONFIG_DIR / "collection_quick.yaml" if quick else DEFAULT_COLLECTION_GRID
    started, load_at_start = time.monotonic(), load_average()
    env = isolated_ros_environment()
    processes = NodeProcesses(out_dir / "logs")
    progress(f"DDS on loopback, domain {env['ROS_DOMAIN_ID']}; node logs in {processes.log_dir}")
    progress(
        "starting the suite: mock driver (fast mode), mic capture, slip detector, trainer "
        "(the planner joins for the transports)"
    )
    audio_topic = start_simulated_workcell(
        processes, out_dir, fast=True, driver_parameters={"reject_friction_violations": False}
    )
    # The trainer reads no clock that matters here (stamps come with the messages): on wall
    # time it skips /clock. The planner starts before the transports (see below).
    processes.start(
        "trainer",
        "tray_transport.ros.trainer_node",
        "trainer up",
        "trainer.yaml",
        {"data_dir": str(out_dir / "trainer")},
    )
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)  # Ctrl-C: KeyboardInterrupt, then clean up
    node = rclpy.create_node("tray_transport_demo", parameter_overrides=[Parameter("use_sim_time", value=True)])
    executor, _ = spin_in_background(node)
    try:
        robot = TrayRobot()
        session = DemoSession(node, robot, audio_topic, out_dir / "transports")
        shutil.rmtree(session.bags_dir, ignore_errors=True)  # a previous run's, in the same folder: made again
        session.bags_dir.mkdir()
        session.client.wait_for_joint_state(timeout=30.0)
        # Every wall time has its machine_context() beside it: on a shared machine it says little alone.
        results: dict = {"quick": quick, "mu_s": {}, "models": {}, "phases": {}}
        phase_start = [started, load_at_start]  # of the phase running: monotonic time, load average

        def phase_done(name: str) -> None:
            now = time.monotonic()
            results["phases"][name] = {
                "wall_time_s": round(now - phase_start[0], 1),
                "machine": machine_context(phase_start[1]),
            }
            phase_start[:] = [now, load_average()]

        progress("1. measuring mu_s by tilting the tray")
        for material in sorted({c.material for c in protocol.configurations} | set(protocol.training.values())):
            probe = TransportedObject(
                f"{material}_probe", (0.0, 0.0, 0.01), protocol.materials[material], 0.05, material
            )
            results["mu_s"][material] = measure_mu_s(session, probe, protocol.start, protocol.tilt_step)
            progress(
                f"  {material}: mu_s = {results['mu_s'][material]:.3f} (simulator: {protocol.materials[material]})"
            )

        phase_done("start-up and tilt test")
        progress(f"2. collecting slip data on the grid of {grid_path.name}")
        collector = GridCollector(
            node,
            CollectionGrid.load(grid_path),
            out_dir / "collection",
            robot,
            audio_topic=audio_topic,
            mock=True,
            progress=progress,
            client=session.client,
            recorder=session.recorder,
        )
        collection_load = load_average()
        results["collection"] = collector.run()
        results["collection"]["machine"] = machine_context(collection_load)

        phase_done("collection")
        progress("3. training the friction models")
        for name, material in protocol.training.items():
            answer = call_service(
                node,
                TrainFrictionModel,
                "train_friction_model",
                TrainFrictionModel.Request(name=name, material=material, mu_s=results["mu_s"][material]),
                timeout=300.0,
            )
            if not answer.success:
                raise RuntimeError(f"training {name} failed: {answer.message}")
            model = answer.model
            results["models"][name] = {
                "material": material,
                "samples": model.num_training_samples,
                "validation_rmse": model.validation_error,
                "alpha_min": min(model.alphas),
                "alpha_max": max(model.alphas),
                "weights_path": model.weights_path,
                **alpha_against_truth(
                    model.weights_path, protocol.materials[material], CONFIG_DIR / "mock_ur5e_driver.yaml"
                ),
            }
            progress(f"  {answer.message}")
        # The planner starts only now: its executor wakes for every /joint_states message, and
        # in fast mode those come at 5x the controller rate; during collection it would take
        # most of a core for nothing. It gets the trained models from /friction_model
        # (transient local) as it starts, as it would after any restart (DemoSession.plan waits
        # for them).
        phase_done("training")
        progress("4. transports: starting planner_node")
        processes.start(
            "planner",
            "tray_transport.ros.planner_node",
            "serving .*plan_transport",
            "planner.yaml",
            {"models_dir": str(out_dir / "trainer" / "models")},
        )
        results["planning_failures"] = []
        results["transports"] = run_transports(
            session, protocol, results["mu_s"], progress, results["planning_failures"]
        )
        phase_done("transports")
        table = summarise(results["transports"])
        keys = ("duration_s", "mean_displacement_mm", "falls")
        results["oracle"] = {
            name: dict(zip(("duration_s", "displacement_mm", "falls"), (m[ORACLE][k] for k in keys)))
            for name, m in table.items()
            if ORACLE in m
        }
        results["against_oracle"] = against_oracle(table)
        results["hearing"] = hearing_summary(results["transports"])
        progress("5. online rounds: the loop live (hear, log, refresh, replan)")
        results["online_rounds"] = run_online_rounds(
            session, protocol, rounds, results["mu_s"], results["oracle"], progress, results["planning_failures"]
        )
        phase_done("online rounds")
        results["wall_time_s"] = time.monotonic() - started
        results["machine"] = machine_context(load_at_start)
        (out_dir / "results.json").write_text(json.dumps(results, indent=2) + "\n")
        report = write_report(protocol, results, out_dir)
        progress(f"6. report: {report} ({results['wall_time_s']:.0f} s in all)")
        return results
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
        processes.stop_all()
