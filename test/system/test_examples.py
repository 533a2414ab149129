"""The scripts of examples/, each run as a reader would run it, its printed numbers checked.

- plan_with_core.py against `tray-transport plan` of the same task (another entry point to the
  same planner) and against the level-tray bound the planner beats by tilting the tray;
- call_plan_transport.py against planner_node and the mock driver started here, its answer
  against the core planner's plan from the driver's joint state;
- read_collection_bag.py on a bag written here as `tray-transport collect` writes one (the same
  topics and types, a grid line's trajectory), against what was written.
"""

import json
import math
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from tray_transport_interfaces.msg import AudioChunk
from tray_transport_interfaces.srv import PlanTransport

from helpers.ros import NodeProcess
from tray_transport.data.collection import CollectionGrid, line_joint_trajectory
from tray_transport.data.recording import SENSOR_DATA_QOS, BagRecorder
from tray_transport.model.description import PAPER_START_POSITIONS, UR_JOINT_NAMES
from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import TrayRobot, level_tray_pose
from tray_transport.physics.friction import STANDARD_GRAVITY, FrictionModel
from tray_transport.planning import PlannerSettings, TransportPlanner, TransportProblem
from tray_transport.resources import CONFIG_DIR, DEFAULT_COLLECTION_GRID
from tray_transport.ros.conversions import nanoseconds_to_time, trajectory_to_msg
from tray_transport.ros.parameters import file_parameters
from tray_transport.ros.processes import node_environment

REPO = Path(__file__).resolve().parents[2]
EXAMPLES = REPO / "examples"
START, GOAL = (0.75, 0.30, 0.20), (0.15, 0.80, 0.20)  # m in `base`: the paper's transport
# A duration is defined to one step of the t_step bisection (ProxSuite may take either of two
# paths now and then): H times the search's tolerance.
SEARCH_RESOLUTION = PlannerSettings().horizon * PlannerSettings().t_step_tolerance


def run_example(name: str, *args: str, timeout: float = 120.0) -> tuple[str, float]:
    """Run examples/<name> with this interpreter as a reader would; its stdout and wall time (s)."""
    started = time.monotonic()
    result = subprocess.run(
        [sys.executable, str(EXAMPLES / name), *args],
        cwd=REPO,
        env=node_environment(),
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert result.returncode == 0, f"{name} failed:\n{result.stdout}\n{result.stderr}"
    return result.stdout, time.monotonic() - started


def number(output: str, label: str) -> float:
    """The number printed after `label:` in the output."""
    found = re.search(rf"^\s*{re.escape(label)}: ([-+0-9.e]+)", output, re.M)
    assert found, f"no {label!r} in:\n{output}"
    return float(found.group(1))


def test_the_examples_stay_short_and_use_no_private_names():
    for script in sorted(EXAMPLES.glob("*.py")):
        text = script.read_text(encoding="utf-8")
        assert len(text.splitlines()) <= 60, f"{script.name} is longer than 60 lines"
        private = re.findall(r"(?:from|import) tray_transport[\w.]*\._\w+|import _\w+|\b\w+\._[a-z]\w*\(", text)
        assert not private, f"{script.name} uses private names: {private}"


# (a) plan_with_core.py ---------------------------------------------------------------------------
def test_plan_with_core_prints_the_plan_the_command_line_tool_makes(tmp_path):
    output, wall_time = run_example("plan_with_core.py")
    duration = number(output, "duration")
    planning_time = number(output, "planning time")
    margin = number(output, "min friction margin")

    cli = subprocess.run(
        [sys.executable, "-m", "tray_transport.apps.cli", "plan", "--mu-s", "0.21", "--centroid", "0", "0", "0.025"],
        cwd=REPO,
        env=node_environment(),
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    reference = json.loads(cli.stdout)
    assert reference["success"]
    assert duration == pytest.approx(reference["duration_s"], abs=SEARCH_RESOLUTION + 1e-4)  # the CLI rounds to 0.1 ms
    assert margin >= 0.0 and reference["min_friction_margin_m_s2"] >= 0.0
    assert 0.0 < planning_time < wall_time
    # A level tray cannot do better than bang-bang acceleration at mu_s g over the distance;
    # the planner tilts the tray into the acceleration and must beat it.
    level_tray_bound = 2.0 * math.sqrt(math.dist(START, GOAL) / (0.21 * STANDARD_GRAVITY))
    assert duration < level_tray_bound


# (b) call_plan_transport.py ----------------------------------------------------------------------
@pytest.fixture(scope="module")
def planner_and_driver(tmp_path_factory):
    """planner_node and the mock driver (its simulated tray off: the example needs the arm's state only)."""
    driver = NodeProcess.module(
        "tray_transport.ros.mock_ur5e_driver_node", "--ros-args", "-p", "simulate_workcell:=false"
    )
    planner = NodeProcess.module(
        "tray_transport.ros.planner_node",
        "--ros-args",
        "--params-file",
        str(CONFIG_DIR / "planner.yaml"),
        "-p",
        f"models_dir:={tmp_path_factory.mktemp('models')}",
    )
    driver.wait_for_line("mock ur5e driver up", timeout=60)
    planner.wait_for_line("serving /plan_transport", timeout=60)
    yield planner, driver
    assert planner.stop() == 0 and driver.stop() == 0, "a node did not exit cleanly on SIGINT"


def wait_until_the_planner_has_a_joint_state(ros_node, timeout: float = 60.0) -> None:
    """Ask with an unreachable goal (refused after the start-state check, before any planning)
    until the refusal is about the goal, not about a missing /joint_states."""
    client = ros_node.create_client(PlanTransport, "/plan_transport")
    assert client.wait_for_service(timeout_sec=timeout)
    request = PlanTransport.Request(start_from_current_state=True, friction_model="coulomb")
    request.goal.header.frame_id, request.goal.pose.position.x, request.goal.pose.orientation.w = "base", 5.0, 1.0
    deadline = time.monotonic() + timeout
    while True:
        future = client.call_async(request)
        while not future.done():
            assert time.monotonic() < deadline, "no answer from /plan_transport"
            time.sleep(0.02)
        message = future.result().message
        if "goal pose" in message:
            break
        assert "/joint_states" in message, message
        assert time.monotonic() < deadline, f"the planner got no /joint_states within {timeout} s: {message}"
        time.sleep(0.2)
    ros_node.destroy_client(client)


def test_call_plan_transport_gets_the_core_planners_plan_from_the_arms_state(planner_and_driver, ros_node):
    wait_until_the_planner_has_a_joint_state(ros_node)
    output, wall_time = run_example("call_plan_transport.py", timeout=180)
    duration = number(output, "duration")
    assert number(output, "last point at") == pytest.approx(duration, abs=1e-6)
    assert re.search(r", 32 points$", output, re.M), output  # points 1..H of the H = 32 plan
    assert number(output, "min friction margin") >= 0.0
    assert 0.0 < number(output, "planning time") < wall_time

    # The driver stands still at its initial positions: plan from there with the core, as the node should.
    q_start = np.array(file_parameters(CONFIG_DIR / "mock_ur5e_driver.yaml")["initial_positions"])
    robot = TrayRobot()
    q_goal = robot.ik_tray_nearest(level_tray_pose(GOAL), "base", q_start)
    cube = TransportedObject("cube", (0.0, 0.0, 0.025), 0.21, 0.05, "PLA")
    offline = TransportPlanner(robot).plan(TransportProblem(q_start, q_goal, [cube], FrictionModel.coulomb()))
    assert offline.success, offline.message
    assert duration == pytest.approx(offline.duration, abs=SEARCH_RESOLUTION)
    for planner_or_driver in planner_and_driver:
        assert planner_or_driver.alive


# (c) read_collection_bag.py ----------------------------------------------------------------------
AUDIO_RATE, CHUNK_FRAMES = 44100, 1024


def test_read_collection_bag_prints_what_the_bag_holds(tmp_path):
    # One execution of the collection grid, its joint trajectory as the collector sends it.
    grid = CollectionGrid.load(DEFAULT_COLLECTION_GRID)
    execution = grid.executions()[0]
    profile = grid.profile(execution)
    trajectory = line_joint_trajectory(TrayRobot(), profile, np.array(PAPER_START_POSITIONS))
    motion_start_ns = 1_000 * 10**9
    plan = trajectory_to_msg(trajectory, nanoseconds_to_time(motion_start_ns))

    # Audio from 0.2 s before the motion start to after its end, one chunk dropped on the way.
    first_index = 7 * CHUNK_FRAMES  # a capture that has been running a while
    chunks = int((profile.duration + 0.4) * AUDIO_RATE / CHUNK_FRAMES)
    dropped = chunks // 2
    audio_start_ns = motion_start_ns - 200_000_000
    states = np.arange(audio_start_ns, audio_start_ns + int((profile.duration + 0.4) * 1e9), 2_000_000)  # 500 Hz

    bag_path = tmp_path / "grid" / "bags" / execution.id
    bag_path.parent.mkdir(parents=True)
    with BagRecorder(bag_path) as bag:
        bag.add_topic("/audio/contact_mic", "tray_transport_interfaces/msg/AudioChunk", SENSOR_DATA_QOS)
        bag.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        bag.add_topic("/scaled_joint_trajectory_controller/joint_trajectory", "trajectory_msgs/msg/JointTrajectory")
        bag.write("/scaled_joint_trajectory_controller/joint_trajectory", audio_start_ns, serialize_message(plan))
        for k in range(chunks):
            stamp_ns = audio_start_ns + round(k * CHUNK_FRAMES * 1e9 / AUDIO_RATE)
            if k == dropped:
                continue
            chunk = AudioChunk(sample_rate=AUDIO_RATE, channels=1, first_sample_index=first_index + k * CHUNK_FRAMES)
            chunk.header.stamp, chunk.header.frame_id = nanoseconds_to_time(stamp_ns), "tray"
            chunk.data = np.full(CHUNK_FRAMES, 0.01 * (k % 7), dtype=np.float32).tolist()
            bag.write("/audio/contact_mic", stamp_ns, serialize_message(chunk))
        for stamp_ns in states:
            state = JointState(name=list(UR_JOINT_NAMES), position=list(PAPER_START_POSITIONS))
            state.header.stamp = nanoseconds_to_time(int(stamp_ns))
            bag.write("/joint_states", int(stamp_ns), serialize_message(state))

    output, _ = run_example("read_collection_bag.py", str(tmp_path / "grid"))
    assert f"bag: {execution.id}" in output
    # The dropped chunk counts as silence: the audio spans the first to the last chunk written.
    assert number(output, "audio") == pytest.approx(chunks * CHUNK_FRAMES / AUDIO_RATE, abs=1e-6)
    assert number(output, "audio start") == pytest.approx(-0.2, abs=1e-6)
    assert number(output, "joint states") == len(states)
    # The planned duration is Ruckig's for the grid line: the last point's time_from_start.
    end = re.search(r"planned trajectory: (\d+) points, ([0-9.]+) s", output)
    assert end, output
    assert int(end.group(1)) == len(profile.times) - 1  # the points after t = 0
    assert float(end.group(2)) == pytest.approx(profile.duration, abs=1e-6)
