"""`tray-transport`: the command-line tool of tray_transport."""

from __future__ import annotations

import argparse
import json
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


def _cmd_sample_run(args) -> int:
    from tray_transport.nodes.sample_run import run_sample

    result = run_sample(duration=args.duration)
    return 0 if result["max_tracking_error_rad"] < 1e-6 else 1


def main(argv=None) -> int:
    from tray_transport.description import DEFAULT_ROBOT_CONFIG, DEFAULT_URDF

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

    sample_run = commands.add_parser(
        "sample-run", help="start the mock driver and check it executing a sample trajectory"
    )
    sample_run.add_argument("--duration", type=float, default=2.0, help="move duration, s")
    sample_run.set_defaults(run=_cmd_sample_run)

    args = parser.parse_args(argv)
    return args.run(args)


if __name__ == "__main__":
    sys.exit(main())
