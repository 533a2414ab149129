"""`tray-transport`: the command-line tool of tray_transport."""

from __future__ import annotations

import argparse
import json
import signal
import sys

import numpy as np


def _cmd_urdf(args) -> int:
    from tray_transport.description import RobotConfig, urdf_xml

    xml = urdf_xml(RobotConfig.load(args.config))
    if args.output == "-":
        sys.stdout.write(xml)
    else:
        with open(args.output, "w", encoding="utf-8") as stream:
            stream.write(xml)
        print(f"wrote {args.output}")
    return 0


def _cmd_ik(args) -> int:
    from tray_transport.robot import TrayRobot, level_tray_pose

    robot = TrayRobot.from_config_file(args.config)
    seed = np.array(args.seed) if args.seed else None
    solutions = robot.ik_tray(level_tray_pose(args.position, args.yaw), args.frame, seed)
    if len(solutions) == 0:
        print(f"unreachable: a level tray at {args.position} m in {args.frame}", file=sys.stderr)
        return 1
    for q in solutions:
        print(json.dumps([round(float(x), 9) for x in q]))
    return 0


def _cmd_plan(args) -> int:
    """Plan offline with the core planner (no ROS), as planner_node would."""
    from tray_transport.description import PAPER_START_POSITIONS
    from tray_transport.friction import FrictionModel, TransportedObject
    from tray_transport.planner import TransportPlanner
    from tray_transport.robot import TrayRobot, level_tray_pose
    from tray_transport.transport_request import (
        RequestError,
        TransportRequest,
        build_problem,
    )

    robot = TrayRobot.from_config_file(args.config)
    objects = [TransportedObject(f"object{i}", tuple(args.centroid), mu) for i, mu in enumerate(args.mu_s)]
    learned = {}
    if args.alpha_quadratic is not None:
        c = args.alpha_quadratic
        learned["quadratic"] = FrictionModel.learned("quadratic", lambda v: (1.0 - c * v**2, -2.0 * c * v))
    request = TransportRequest(
        goal_pose=level_tray_pose(args.goal), goal_frame="base", objects=objects,
        friction_model=args.friction_model, duration=args.duration, start_pose=level_tray_pose(args.start),
    )
    try:
        problem = build_problem(request, robot, None, np.array(PAPER_START_POSITIONS), learned, None)
    except RequestError as error:
        print(f"refused: {error}", file=sys.stderr)
        return 2
    result = TransportPlanner(robot).plan(problem)
    summary = {
        "success": result.success,
        "message": result.message,
        "duration_s": round(result.duration, 4),
        "planning_time_s": round(result.planning_time, 3),
        "sqp_iterations": result.sqp_iterations,
        "search_steps": result.search_steps,
        "min_friction_margin_m_s2": round(result.min_friction_margin, 5),
    }
    print(json.dumps(summary, indent=2))
    if args.output and result.success:
        trajectory = result.trajectory(robot.joint_names)
        with open(args.output, "w", encoding="utf-8") as stream:
            json.dump(
                {
                    "joint_names": list(trajectory.joint_names),
                    "time_from_start": trajectory.times.tolist(),
                    "positions": trajectory.positions.tolist(),
                    "velocities": trajectory.velocities.tolist(),
                    "accelerations": trajectory.accelerations.tolist(),
                },
                stream,
            )
    return 0 if result.success else 1


def _cmd_sample_run(args) -> int:
    from tray_transport.nodes.sample_run import run_sample

    result = run_sample(duration=args.duration)
    return 0 if result["max_tracking_error_rad"] < 1e-6 else 1


def _cmd_collect(args) -> int:
    from tray_transport.nodes.collector import collect

    summary = collect(args.out, args.grid, start_mock=args.start_mock, fast=not args.real_time,
                      detector=None if args.no_detector else args.detector, audio_topic=args.audio_topic)
    return 0 if summary["ran"] + summary["already_recorded"] == summary["executions"] else 1


def _cmd_demo(args) -> int:
    from tray_transport.nodes.demo import run_demo

    run_demo(args.out, quick=args.quick)
    return 0


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def main(argv=None) -> int:
    from tray_transport.description import (
        CONFIG_DIR,
        DEFAULT_COLLECTION_GRID,
        DEFAULT_ROBOT_CONFIG,
        DEFAULT_URDF,
    )

    parser = argparse.ArgumentParser(prog="tray-transport", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)

    urdf = commands.add_parser("urdf", help="write the URDF generated from the robot config")
    urdf.add_argument("--config", default=str(DEFAULT_ROBOT_CONFIG))
    urdf.add_argument("--output", default=str(DEFAULT_URDF), help="file to write, or - for stdout")
    urdf.set_defaults(run=_cmd_urdf)

    ik = commands.add_parser("ik", help="joint solutions for a level tray at a position")
    ik.add_argument("position", type=float, nargs=3, metavar=("X", "Y", "Z"), help="tray position, m")
    ik.add_argument("--yaw", type=float, default=0.0, help="tray yaw about z, rad")
    ik.add_argument("--frame", default="base", choices=("base", "base_link"))
    ik.add_argument("--seed", type=float, nargs=6, help="joint angles to be nearest to, rad")
    ik.add_argument("--config", default=str(DEFAULT_ROBOT_CONFIG))
    ik.set_defaults(run=_cmd_ik)

    plan = commands.add_parser("plan", help="plan a transport offline (no ROS) and print its diagnostics")
    plan.add_argument("--start", type=float, nargs=3, default=[0.75, 0.30, 0.20], help="level tray start, m in base")
    plan.add_argument("--goal", type=float, nargs=3, default=[0.15, 0.80, 0.20], help="level tray goal, m in base")
    plan.add_argument("--mu-s", type=float, nargs="+", default=[0.21], help="one object per value")
    plan.add_argument("--centroid", type=float, nargs=3, default=[0.0, 0.0, 0.025], help="tray frame, m")
    plan.add_argument("--friction-model", default="coulomb", help="none, coulomb or quadratic")
    plan.add_argument("--alpha-quadratic", type=float, help="c of the test model alpha = 1 - c v^2 ('quadratic')")
    plan.add_argument("--duration", type=float, default=0.0, help="s; 0: time-optimal")
    plan.add_argument("--output", help="write the trajectory as JSON here")
    plan.add_argument("--config", default=str(DEFAULT_ROBOT_CONFIG))
    plan.set_defaults(run=_cmd_plan)

    sample_run = commands.add_parser(
        "sample-run", help="start the mock driver and check it executing a sample trajectory"
    )
    sample_run.add_argument("--duration", type=float, default=2.0, help="move duration, s")
    sample_run.set_defaults(run=_cmd_sample_run)

    collect = commands.add_parser(
        "collect", help="run the data-collection grid through the driver, recording every execution"
    )
    collect.add_argument("--out", required=True, help="output folder (bags, manifest.jsonl); reused to resume")
    collect.add_argument("--grid", default=str(DEFAULT_COLLECTION_GRID), help="grid YAML (config/collection.yaml)")
    collect.add_argument("--quick", dest="grid", action="store_const", const=str(CONFIG_DIR / "collection_quick.yaml"),
                         help="the small grid of config/collection_quick.yaml")
    collect.add_argument("--start-mock", action="store_true",
                         help="start the mock driver and a slip detector here (otherwise use the running driver)")
    collect.add_argument("--real-time", action="store_true", help="with --start-mock: real time instead of fast mode")
    collect.add_argument("--detector", default="slip_detector", help="name of the slip detector node to calibrate")
    collect.add_argument("--no-detector", action="store_true", help="no slip detector: record only")
    collect.add_argument("--audio-topic", default="/audio/contact_mic", help="microphone topic to record")
    collect.set_defaults(run=_cmd_collect)

    demo = commands.add_parser(
        "demo", help="the whole workcell loop and the paper's evaluation on the simulated workcell, with a report"
    )
    demo.add_argument("--out", default="demo_output", help="folder for logs, data, results.json and report.md")
    demo.add_argument("--quick", action="store_true", help="the small variant (CI): fewer configurations and runs")
    demo.set_defaults(run=_cmd_demo)

    args = parser.parse_args(argv)
    signal.signal(signal.SIGTERM, _interrupt)  # `kill` stops a command as Ctrl-C does: its nodes stopped too
    try:
        return args.run(args)
    except KeyboardInterrupt:
        print("interrupted: the nodes this command started were stopped", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
