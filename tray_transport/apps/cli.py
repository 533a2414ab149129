"""`tray-transport`: the command-line tool of tray_transport."""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
from pathlib import Path

import numpy as np


def _cmd_urdf(args) -> int:
    from tray_transport.model.description import RobotConfig, urdf_xml

    xml = urdf_xml(RobotConfig.load(args.config))
    if args.output == "-":
        sys.stdout.write(xml)
    else:
        with open(args.output, "w", encoding="utf-8") as stream:
            stream.write(xml)
        print(f"wrote {args.output}")
    return 0


def _cmd_ik(args) -> int:
    from tray_transport.model.robot import TrayRobot, level_tray_pose

    robot = TrayRobot.from_config_file(args.config)
    seed = np.array(args.seed) if args.seed else None
    position = [args.x, args.y, args.z]
    solutions = robot.ik_tray(level_tray_pose(position, args.yaw), args.frame, seed)
    if len(solutions) == 0:
        print(f"unreachable: a level tray at {position} m in {args.frame}", file=sys.stderr)
        return 1
    for q in solutions:
        print(json.dumps([round(float(x), 9) for x in q]))
    return 0


def _cmd_plan(args) -> int:
    """Plan offline with the core planner (no ROS), as planner_node would."""
    from tray_transport.model.description import PAPER_START_POSITIONS
    from tray_transport.model.objects import TransportedObject
    from tray_transport.model.robot import TrayRobot, level_tray_pose
    from tray_transport.physics.friction import FrictionModel
    from tray_transport.planning import PlannerSettings, TransportPlanner
    from tray_transport.planning.request import RequestError, TransportRequest, build_problem

    robot = TrayRobot.from_config_file(args.config)
    objects = [TransportedObject(f"object{i}", tuple(args.centroid), mu) for i, mu in enumerate(args.mu_s)]
    learned = {}
    if args.alpha_quadratic is not None:
        c = args.alpha_quadratic
        learned["quadratic"] = FrictionModel.learned("quadratic", lambda v: (1.0 - c * v**2, -2.0 * c * v))
    request = TransportRequest(
        goal_pose=level_tray_pose(args.goal),
        goal_frame="base",
        objects=objects,
        friction_model=args.friction_model,
        duration=args.duration,
        start_pose=level_tray_pose(args.start),
    )
    try:
        problem = build_problem(request, robot, None, np.array(PAPER_START_POSITIONS), learned, None)
    except RequestError as error:
        args.parser.error(f"refused: {error}")  # exits 2, as for any other invalid argument
    result = TransportPlanner(robot, PlannerSettings(max_planning_time=args.max_planning_time)).plan(problem)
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
    from tray_transport.apps.sample_run import run_sample

    result = run_sample(duration=args.duration)
    return 0 if result["max_tracking_error_rad"] < 1e-6 else 1


def _cmd_collect(args) -> int:
    from tray_transport.apps.collect import collect

    summary = collect(
        args.out,
        args.grid,
        start_mock=args.start_mock,
        fast=not args.real_time,
        detector=None if args.no_detector else args.detector,
        audio_topic=args.audio_topic,
    )
    return 0 if summary["ran"] + summary["already_recorded"] == summary["executions"] else 1


def _cmd_calibrate(args) -> int:
    from tray_transport.apps.hearing_bags import run_calibrate

    return run_calibrate(args)


def _cmd_detect(args) -> int:
    from tray_transport.apps.hearing_bags import run_detect

    return run_detect(args)


def _cmd_demo(args) -> int:
    from tray_transport.apps.demo import run_demo

    run_demo(args.out, quick=args.quick)
    return 0


# Argument types: each turns the text of one argument into its value or raises
# argparse.ArgumentTypeError, so that a bad argument gets argparse's usage message and exit
# status 2 before the command starts anything.


def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"not a finite number: {text!r}")
    return value


def _non_negative_float(text: str) -> float:
    value = _finite_float(text)
    if value < 0.0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def _positive_float(text: str) -> float:
    value = _finite_float(text)
    if value <= 0.0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def _robot_config(text: str) -> str:
    """A robot configuration file (config/ur5e.yaml) that loads."""
    import yaml

    from tray_transport.model.description import RobotConfig

    try:
        RobotConfig.load(text)
    except (OSError, KeyError, TypeError, ValueError, yaml.YAMLError) as error:
        raise argparse.ArgumentTypeError(f"not a robot configuration that loads: {text}: {_reason(error)}") from error
    return text


def _collection_grid(text: str) -> str:
    """A collection grid file (config/collection.yaml) that loads and passes its checks."""
    import yaml

    from tray_transport.data.collection import CollectionGrid

    try:
        CollectionGrid.load(text)
    except (OSError, KeyError, TypeError, ValueError, yaml.YAMLError) as error:
        raise argparse.ArgumentTypeError(f"not a collection grid that loads: {text}: {_reason(error)}") from error
    return text


def _reason(error: Exception) -> str:
    if isinstance(error, OSError):
        return error.strerror or str(error)
    if isinstance(error, KeyError):
        return f"no {error.args[0]!r} in it"
    return str(error)


def _output_file(text: str) -> str:
    """A file to write: its folder exists and it is not a folder itself; '-' passes (stdout)."""
    path = Path(text)
    if text != "-" and (path.is_dir() or not path.absolute().parent.is_dir()):
        raise argparse.ArgumentTypeError(
            f"cannot write {text}: " + ("it is a folder" if path.is_dir() else "its folder does not exist")
        )
    return text


def _output_folder(text: str) -> str:
    """A folder to write into, made (with its parents) if missing: nothing on its path is a file."""
    for existing in (Path(text).absolute(), *Path(text).absolute().parents):
        if existing.exists():
            if not existing.is_dir():
                raise argparse.ArgumentTypeError(f"cannot make the folder {text}: {existing} is a file")
            if not os.access(existing, os.W_OK | os.X_OK):
                raise argparse.ArgumentTypeError(f"cannot write into {text}: {existing} is not writable")
            return text
    return text


def _ros_node_name(text: str) -> str:
    from rclpy.exceptions import InvalidNodeNameException
    from rclpy.validate_node_name import validate_node_name

    try:
        validate_node_name(text)
    except InvalidNodeNameException as error:  # its message points at the bad character
        raise argparse.ArgumentTypeError(str(error)) from None
    return text


def _ros_topic_name(text: str) -> str:
    """A topic name, absolute or relative: valid as written and once expanded for the command's node."""
    from rclpy.exceptions import InvalidTopicNameException
    from rclpy.expand_topic_name import expand_topic_name
    from rclpy.validate_full_topic_name import validate_full_topic_name
    from rclpy.validate_topic_name import validate_topic_name

    try:
        validate_topic_name(text)
        validate_full_topic_name(expand_topic_name(text, "tray_transport_collect", "/"))
    except (InvalidTopicNameException, ValueError) as error:  # ValueError: a substitution rcl does not know
        raise argparse.ArgumentTypeError(str(error)) from None
    return text


def build_parser() -> argparse.ArgumentParser:
    """The parser of `tray-transport` and its subcommands (each names its handler as `run`)."""
    from tray_transport.planning import PlannerSettings
    from tray_transport.resources import CONFIG_DIR, DEFAULT_COLLECTION_GRID, DEFAULT_ROBOT_CONFIG, DEFAULT_URDF

    parser = argparse.ArgumentParser(prog="tray-transport", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def command(name: str, handler, help_text: str) -> argparse.ArgumentParser:
        subparser = commands.add_parser(name, help=help_text, description=help_text)
        subparser.set_defaults(run=handler, parser=subparser)
        return subparser

    robot_config = dict(type=_robot_config, default=str(DEFAULT_ROBOT_CONFIG), help="robot configuration YAML")

    urdf = command("urdf", _cmd_urdf, "write the URDF generated from the robot config")
    urdf.add_argument("--config", **robot_config)
    urdf.add_argument("--output", type=_output_file, default=str(DEFAULT_URDF), help="file to write, or - for stdout")

    ik = command("ik", _cmd_ik, "joint solutions for a level tray at a position")
    # Three positionals, not one of nargs=3: argparse cannot print a tuple metavar of a positional.
    for axis in "xyz":
        ik.add_argument(axis, type=_finite_float, metavar=axis.upper(), help=f"tray position along {axis}, m")
    ik.add_argument("--yaw", type=_finite_float, default=0.0, help="tray yaw about z, rad")
    ik.add_argument("--frame", default="base", choices=("base", "base_link"), help="frame of the position")
    ik.add_argument("--seed", type=_finite_float, nargs=6, metavar="Q", help="joint angles to be nearest to, rad")
    ik.add_argument("--config", **robot_config)

    plan = command("plan", _cmd_plan, "plan a transport offline (no ROS) and print its diagnostics")
    point = dict(type=_finite_float, nargs=3, metavar=("X", "Y", "Z"))
    plan.add_argument("--start", **point, default=[0.75, 0.30, 0.20], help="level tray start, m in base")
    plan.add_argument("--goal", **point, default=[0.15, 0.80, 0.20], help="level tray goal, m in base")
    plan.add_argument("--mu-s", type=_finite_float, nargs="+", default=[0.21], help="one object per value")
    plan.add_argument("--centroid", **point, default=[0.0, 0.0, 0.025], help="tray frame, m")
    plan.add_argument(
        "--friction-model",
        default="coulomb",
        choices=("none", "coulomb", "quadratic"),
        help="quadratic: the test model of --alpha-quadratic",
    )
    plan.add_argument(
        "--alpha-quadratic",
        type=_finite_float,
        metavar="C",
        help="c of the test model alpha = 1 - c v^2 (m/s)^-2, with --friction-model quadratic",
    )
    plan.add_argument("--duration", type=_non_negative_float, default=0.0, help="s; 0: time-optimal")
    plan.add_argument(
        "--max-planning-time",
        type=_positive_float,
        default=PlannerSettings.max_planning_time,
        help="s the planner may take before it gives up",
    )
    plan.add_argument("--output", type=_output_file, help="write the trajectory as JSON here")
    plan.add_argument("--config", **robot_config)

    sample_run = command(
        "sample-run", _cmd_sample_run, "start the mock driver and check it executing a sample trajectory"
    )
    sample_run.add_argument("--duration", type=_positive_float, default=2.0, help="move duration, s")

    collect = command(
        "collect", _cmd_collect, "run the data-collection grid through the driver, recording every execution"
    )
    collect.add_argument(
        "--out", required=True, type=_output_folder, help="output folder (bags, manifest.jsonl); reused to resume"
    )
    grid = collect.add_mutually_exclusive_group()
    grid.add_argument(
        "--grid", type=_collection_grid, default=str(DEFAULT_COLLECTION_GRID), help="grid YAML (config/collection.yaml)"
    )
    grid.add_argument(
        "--quick",
        dest="grid",
        action="store_const",
        const=str(CONFIG_DIR / "collection_quick.yaml"),
        help="the small grid of config/collection_quick.yaml",
    )
    collect.add_argument(
        "--start-mock",
        action="store_true",
        help="start the mock driver and a slip detector here (otherwise use the running driver)",
    )
    collect.add_argument("--real-time", action="store_true", help="with --start-mock: real time instead of fast mode")
    detector = collect.add_mutually_exclusive_group()
    detector.add_argument(
        "--detector", type=_ros_node_name, default="slip_detector", help="name of the slip detector node to calibrate"
    )
    detector.add_argument("--no-detector", action="store_true", help="no slip detector: record only")
    collect.add_argument(
        "--audio-topic",
        type=_ros_topic_name,
        default="audio/contact_mic",
        help="microphone topic to record (with --start-mock: the simulated microphone's)",
    )

    bags = dict(nargs="+", metavar="BAG", help="recorded bags (the collector's layout) or recording folders")
    calibrate = command(
        "calibrate", _cmd_calibrate, "calibrate the slip detector on object-free bags of any motions (no ROS)"
    )
    calibrate.add_argument("--out", required=True, type=_output_folder, help="folder for slip_calibration.npz")
    calibrate.add_argument("bags", **bags)
    detect = command(
        "detect", _cmd_detect, "hear the first slide in each bag; one JSON object per bag per line (no ROS)"
    )
    detect.add_argument("--calibration", required=True, help="folder written by tray-transport calibrate")
    detect.add_argument("--mu-s", type=_positive_float, default=0.21, help="the object's static friction")
    detect.add_argument("--centroid", **point, default=[0.0, 0.0, 0.025], help="the object's centroid, tray frame, m")
    detect.add_argument("--object-name", default="object", help="the object's name in the output")
    detect.add_argument("bags", **bags)

    demo = command(
        "demo", _cmd_demo, "the whole workcell loop and the paper's evaluation on the simulated workcell, with a report"
    )
    demo.add_argument(
        "--out", type=_output_folder, default="demo_output", help="folder for logs, data, results.json and report.md"
    )
    demo.add_argument("--quick", action="store_true", help="the small variant (CI): fewer configurations and runs")

    view = command(
        "view",
        _cmd_view,
        "a live web view of the running cell (or of a bag): prints its URL first, serves until Ctrl-C",
    )
    view.add_argument("bag", nargs="?", type=_existing_bag, metavar="BAG", help="replay this bag instead")
    view.add_argument("--port", type=_port, default=8080, help="port of the page")
    view.add_argument("--host", default="127.0.0.1", help="address to serve on (0.0.0.0: every interface)")
    view.add_argument("--namespace", default="", help="the cell's namespace (/cell1); its ROS_DOMAIN_ID from the env")
    view.add_argument("--audio-topic", type=_ros_topic_name, default="audio/contact_mic", help="microphone topic")
    return parser


def _check_combinations(args) -> None:
    """Rules between arguments that argparse cannot express; a broken one exits 2 with its usage."""
    if args.command == "collect" and args.real_time and not args.start_mock:
        args.parser.error("--real-time applies only with --start-mock (a running driver keeps its own clock)")
    if args.command == "plan" and (args.friction_model == "quadratic") != (args.alpha_quadratic is not None):
        args.parser.error("--friction-model quadratic and --alpha-quadratic C go together")


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def _cmd_view(args) -> int:
    from tray_transport.ros.view_node import run_view

    return run_view(args.bag, args.port, args.host, args.namespace, args.audio_topic)


def _port(text: str) -> int:
    port = int(text)
    if not 1 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"a port is 1..65535, got {port}")
    return port


def _existing_bag(text: str) -> str:
    if not Path(text).exists():
        raise argparse.ArgumentTypeError(f"no bag or recording folder at {text}")
    return text


def main(argv=None) -> int:
    parser = build_parser()
    args, unknown = parser.parse_known_args(argv)
    if unknown:  # argparse would report them with the top-level usage, not the subcommand's
        args.parser.error(f"unrecognized arguments: {' '.join(unknown)}")
    _check_combinations(args)
    signal.signal(signal.SIGTERM, _interrupt)  # `kill` stops a command as Ctrl-C does: its nodes stopped too
    try:
        return args.run(args)
    except KeyboardInterrupt:
        print("interrupted: the nodes this command started were stopped", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
