"""Plan the paper's transport with the core planner: no ROS, no running nodes.

A PLA cube (mu_s 0.21) at the centre of the tray; the tray level from (0.75, 0.30, 0.20) m to
(0.15, 0.80, 0.20) m in the UR5e's `base` frame; Coulomb friction. The planner returns the
fastest trajectory it finds whose every 500 Hz sample, as the joint trajectory controller
executes it, keeps the cube inside its friction cone.

    .venv/bin/python examples/plan_with_core.py
"""

import sys

import numpy as np

from tray_transport.model.description import PAPER_START_POSITIONS
from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import TrayRobot, level_tray_pose
from tray_transport.physics.friction import FrictionModel
from tray_transport.planning import TransportPlanner, TransportProblem


def main() -> int:
    robot = TrayRobot()  # the UR5e and its tray, from config/ur5e.yaml

    # Joint angles (rad) that put the tray level at the start and goal positions (m, `base`):
    # the IK solution nearest the paper's start pose (elbow up), then the goal's nearest to it.
    q_start = robot.ik_tray_nearest(level_tray_pose([0.75, 0.30, 0.20]), "base", np.array(PAPER_START_POSITIONS))
    q_goal = robot.ik_tray_nearest(level_tray_pose([0.15, 0.80, 0.20]), "base", q_start)

    # The cube: centroid 25 mm above the tray's centre (`tray` frame, m), mass in kg.
    cube = TransportedObject("cube", centroid=(0.0, 0.0, 0.025), mu_s=0.21, mass=0.05, material="PLA")

    # duration 0 (the default): as fast as the friction cone and the joint limits allow.
    problem = TransportProblem(q_start, q_goal, [cube], FrictionModel.coulomb())
    result = TransportPlanner(robot).plan(problem)
    if not result.success:
        print(f"no plan: {result.message}", file=sys.stderr)
        return 1

    print(f"duration: {result.duration:.6f} s")
    print(f"planning time: {result.planning_time:.3f} s")
    # The smallest of mu s - ||t|| over the 500 Hz samples: >= 0 means the cube does not slide.
    print(f"min friction margin: {result.min_friction_margin:.6f} m/s^2")
    print(f"time-optimal: {result.time_optimal} ({result.message})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
