"""Transport a cube with TransportClient: plan, execute and listen for slips, with no rclpy in this script.

Needs the suite running (the mock driver, planner_node, transport_executor_node), e.g.
`ros2 launch tray_transport workcell_mock.launch.py`. The arm must be at rest at the start pose.

    python examples/transport_with_client.py [--namespace /cell1]
"""

import argparse

from tray_transport.model.objects import TransportedObject
from tray_transport.ros.transport_client import TaskResult, TransportClient

START, GOAL = (0.75, 0.30, 0.20), (0.15, 0.80, 0.20)  # m, tray origin in `base` (the paper's transport)
PHASES = {1: "planning", 2: "starting", 3: "executing", 4: "settling"}

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--namespace", default="", help="the cell's namespace (default: the root)")
arguments = parser.parse_args()

cube = TransportedObject(name="cube", centroid=(0.0, 0.0, 0.025), mu_s=0.21, mass=0.05, material="PLA")
with TransportClient(namespace=arguments.namespace) as client:
    if not client.transport(goal=GOAL, start=START, objects=[cube], friction_model="coulomb"):
        raise SystemExit("the transport goal was rejected")
    last_phase = None
    while not client.is_task_complete():
        feedback = client.get_feedback()
        if feedback is not None and feedback.phase != last_phase:
            last_phase = feedback.phase
            print(f"{PHASES.get(feedback.phase, feedback.phase)} at {feedback.elapsed:.2f} s")
    result = client.result
    print(f"result: {client.get_result().name}")
    print(f"message: {result.message}")
    print(f"duration: {result.duration:.4f}")
    print(f"planning time: {result.planning_time:.3f}")
    print(f"min friction margin: {result.min_friction_margin:.4f}")
    print(f"points: {len(result.trajectory.points)}")
    print(f"slips heard: {len(result.slips)}")
    if client.get_result() is not TaskResult.SUCCEEDED:
        raise SystemExit(1)
