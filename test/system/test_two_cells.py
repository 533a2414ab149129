"""Two complete cells on one ROS domain, under /cell1 and /cell2, do not cross.

Each cell is the mock driver, mic_capture, the slip detector, the trainer and the planner, each
with its config/*.yaml, started with `-r __ns:=/cellN` (tray_transport.ros.processes), on wall
time. Each arm starts at a pose of its own and each trainer republishes a model of its own at
start. Shown: every topic and service of a cell's nodes is under its namespace except the global
ones (ROS convention), and every endpoint of a cell's topic belongs to that cell; each planner
plans from its own cell's joint states and knows only its own cell's model; a trajectory sent to
/cell1's controller moves cell1's arm and leaves cell2's where it was.

Before the names were relative, both planners served /plan_transport and both drivers took
/scaled_joint_trajectory_controller/joint_trajectory: a trajectory for one cell moved both arms.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from tray_transport_interfaces.srv import PlanTransport

from tray_transport.learning.alpha_model import train_alpha
from tray_transport.model.description import PAPER_START_POSITIONS
from tray_transport.model.robot import TrayRobot, level_tray_pose
from tray_transport.ros.conversions import nanoseconds_to_time
from tray_transport.ros.driver_client import DriverClient, call_service, wait_until
from tray_transport.ros.processes import NodeProcesses

GOAL = (0.15, 0.80, 0.20)  # m in `base`, tray level: the paper's goal
ROBOT = TrayRobot()
STARTS = {  # each arm's pose at start-up (rad), a few tenths of a radian apart
    "/cell1": np.array(PAPER_START_POSITIONS),
    "/cell2": ROBOT.ik_tray_nearest(level_tray_pose((0.60, 0.50, 0.25)), seed=PAPER_START_POSITIONS),
}
MODELS = {"/cell1": "cell1_model", "/cell2": "cell2_model"}
# Global by ROS convention: the log, parameter events, diagnostics (the aggregator's) and the sim clock.
GLOBAL = {"/rosout", "/parameter_events", "/diagnostics", "/clock"}
NODE_NAMES = (
    "mock_ur5e_driver",
    "mock_ur5e_driver_follow_joint_trajectory",  # the driver's FollowJointTrajectory, a node of its own
    "mic_capture",
    "slip_detector",
    "trainer",
    "planner",
    "planner_joint_states",
)
WAIT = 60.0  # s: a generous deadline for conditions on a loaded machine


def save_model(models_dir, name: str) -> None:
    """A small trained alpha(v) (a falling line from 0.9), saved as the trainer saves it: <name>_v1.pt."""
    speeds = np.linspace(0.1, 0.6, 12)
    trained = train_alpha(speeds, 0.9 - 0.3 * speeds, name=name, material="PLA", mu_s=0.21, epochs=300)
    models_dir.mkdir(parents=True)
    trained.save(models_dir / f"{name}_v1.pt")


def start_cell(namespace: str, root) -> NodeProcesses:
    data = root / namespace.strip("/")
    save_model(data / "trainer" / "models", MODELS[namespace])
    processes = NodeProcesses(data / "logs", namespace=namespace)
    try:
        processes.start(
            "mock_ur5e_driver",
            "tray_transport.ros.mock_ur5e_driver_node",
            "driver up",
            "mock_ur5e_driver.yaml",
            {"initial_positions": STARTS[namespace].tolist()},
        )
        processes.start(
            "mic_capture",
            "tray_transport.ros.mic_capture_node",
            "mic capture up",
            "mic_capture.yaml",
            {"source": "sim", "record_dir": str(data / "recordings")},
        )
        processes.start(
            "slip_detector",
            "tray_transport.ros.slip_detector_node",
            "slip detector up",
            "slip_detector.yaml",
            {"data_dir": str(data / "noise")},
        )
        processes.start(
            "trainer",
            "tray_transport.ros.trainer_node",
            "1 saved models republished",
            "trainer.yaml",
            {"data_dir": str(data / "trainer")},
        )
        # Both planners may read weights from under the shared root: had the friction_model topics crossed,
        # a planner would take the other cell's model too.
        processes.start(
            "planner",
            "tray_transport.ros.planner_node",
            "serving .*plan_transport",
            "planner.yaml",
            {"models_dir": str(root)},
        )
    except BaseException:
        processes.stop_all()
        raise
    return processes


@pytest.fixture(scope="module")
def cells(tmp_path_factory):
    root = tmp_path_factory.mktemp("cells")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("HOME", str(root))  # '~' in the config files: nothing of the real home is read or made
        started = {}
        try:
            for namespace in STARTS:
                started[namespace] = start_cell(namespace, root)
            yield started
        finally:
            for processes in started.values():
                codes = processes.stop_all()
                assert all(code == 0 for code in codes.values()), codes


@pytest.fixture(scope="module")
def clients(cells, ros_node):
    """A DriverClient of each cell on the test node (root namespace): the cells' names, fully qualified."""
    found = {
        namespace: DriverClient(
            ros_node,
            f"{namespace}/joint_states",
            f"{namespace}/scaled_joint_trajectory_controller/joint_trajectory",
        )
        for namespace in cells
    }
    for client in found.values():
        client.wait_for_joint_state(timeout=WAIT)
    return found


def wait_for_nodes(node, namespace: str) -> None:
    deadline = time.monotonic() + WAIT
    while not set(NODE_NAMES) <= {n for n, ns in node.get_node_names_and_namespaces() if ns == namespace}:
        assert time.monotonic() < deadline, f"not every node of {namespace} is on the graph"
        time.sleep(0.1)


def names_of(node, name: str, namespace: str) -> set[str]:
    """Every topic and service node `namespace/name` publishes, subscribes, serves or calls."""
    found = set()
    for query in (
        node.get_publisher_names_and_types_by_node,
        node.get_subscriber_names_and_types_by_node,
        node.get_service_names_and_types_by_node,
        node.get_client_names_and_types_by_node,
    ):
        found |= {topic for topic, _ in query(name, namespace)}
    return found


def test_every_name_of_a_cell_is_under_its_namespace_but_the_global_ones(cells, ros_node):
    for namespace in cells:
        wait_for_nodes(ros_node, namespace)
        for name in NODE_NAMES:
            names = names_of(ros_node, name, namespace)
            assert names, f"{namespace}/{name} shows no names"
            outside = {n for n in names if not n.startswith(namespace + "/")} - GLOBAL
            assert not outside, f"{namespace}/{name} uses names outside its namespace: {sorted(outside)}"
    # The names the cell is there for, where they belong.
    cell1 = names_of(ros_node, "planner", "/cell1") | names_of(ros_node, "planner_joint_states", "/cell1")
    assert {"/cell1/plan_transport", "/cell1/friction_model", "/cell1/joint_states"} <= cell1
    assert "/cell1/slip_detector/calibrate" in names_of(ros_node, "slip_detector", "/cell1")


def test_every_endpoint_of_a_cells_topic_belongs_to_that_cell(cells, ros_node):
    test_node = (ros_node.get_name(), ros_node.get_namespace())
    for namespace in cells:
        wait_for_nodes(ros_node, namespace)
        topics = [t for t, _ in ros_node.get_topic_names_and_types() if t.startswith(namespace + "/")]
        assert {f"{namespace}/{t}" for t in ("slip_events", "friction_model", "audio/contact_mic")} <= set(topics)
        for topic in topics:
            endpoints = ros_node.get_publishers_info_by_topic(topic) + ros_node.get_subscriptions_info_by_topic(topic)
            strangers = {
                (e.node_name, e.node_namespace) for e in endpoints if (e.node_name, e.node_namespace) != test_node
            } - {(name, namespace) for name in NODE_NAMES}
            assert not strangers, f"{topic} of {namespace} is used by {strangers}"


def plan(node, namespace: str, friction_model: str, until_known: bool = True) -> PlanTransport.Response:
    """A plan from the arm's current state to GOAL on namespace's planner. until_known: a refusal for a model
    or a joint state not arrived yet (the planner has just started) is asked again, for up to WAIT s."""
    request = PlanTransport.Request(friction_model=friction_model, start_from_current_state=True)
    request.goal.header.frame_id = "base"
    request.goal.pose.position.x, request.goal.pose.position.y, request.goal.pose.position.z = GOAL
    request.goal.pose.orientation.w = 1.0
    deadline = time.monotonic() + WAIT
    while True:
        answer = call_service(node, PlanTransport, f"{namespace}/plan_transport", request, timeout=WAIT)
        waiting = "unknown friction_model" in answer.message or "no /joint_states" in answer.message
        if answer.success or not (until_known and waiting) or time.monotonic() > deadline:
            return answer
        time.sleep(0.2)


def test_each_planner_plans_from_its_own_arm_with_only_its_own_model(cells, clients, ros_node):
    for namespace, other in (("/cell1", "/cell2"), ("/cell2", "/cell1")):
        answer = plan(ros_node, namespace, MODELS[namespace])
        assert answer.success, f"{namespace}: {answer.message}"
        first = np.array(answer.trajectory.points[0].positions)  # one step (tens of ms) from the start, at rest
        assert np.abs(first - STARTS[namespace]).max() < 0.01, f"{namespace} did not plan from its own arm"
        assert np.abs(first - STARTS[other]).max() > 0.1
        # Its own model is known by now: had the other cell's been published to it, it would be known too.
        foreign = plan(ros_node, namespace, MODELS[other], until_known=False)
        assert not foreign.success and "unknown friction_model" in foreign.message, foreign.message
        assert MODELS[namespace] in foreign.message  # the models it knows, listed


def test_a_trajectory_sent_to_one_cell_moves_only_its_arm(cells, clients, ros_node):
    answer = plan(ros_node, "/cell1", "coulomb")
    assert answer.success, answer.message
    q_cell2 = clients["/cell2"].wait_for_joint_state()
    start_ns = ros_node.get_clock().now().nanoseconds + int(1e9)  # 1 s ahead: the driver refuses a late one
    answer.trajectory.header.stamp = nanoseconds_to_time(start_ns)
    clients["/cell1"].wait_for_trajectory_subscriber(timeout=WAIT)
    clients["/cell1"].publish(answer.trajectory)
    wait_until(ros_node, start_ns + int((answer.duration + 0.5) * 1e9))
    goal = np.array(answer.trajectory.points[-1].positions)
    np.testing.assert_allclose(clients["/cell1"].wait_for_joint_state(), goal, atol=1e-9)
    assert np.abs(goal - STARTS["/cell1"]).max() > 0.1  # it did move
    np.testing.assert_array_equal(clients["/cell2"].wait_for_joint_state(), q_cell2)
    np.testing.assert_array_equal(q_cell2, STARTS["/cell2"])
