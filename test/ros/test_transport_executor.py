"""transport_executor_node over DDS: execute_transport against planner_node and the mock driver.

Every outcome it can produce here: succeeded (the arm at the plan's end, the objects latched on
tray_objects, the slips inside the execution's stamp window and only those), invalid goal,
planning failed, start mismatch, controller rejected (the mock's friction check refusing a plan
made without friction for a cube on its tray), canceled while planning (nothing moves) and
while executing (the arm stops short of the goal, at rest).
"""

import time

import numpy as np
import pytest
from action_msgs.msg import GoalStatus
from geometry_msgs.msg import Point, PoseStamped
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from tray_transport_interfaces.action import ExecuteTransport
from tray_transport_interfaces.msg import SlipEvent, TransportObject, TrayObjects
from tray_transport_interfaces.srv import SetObjects

from helpers.ros import NodeProcess, Topic
from tray_transport.model.robot import TrayRobot
from tray_transport.resources import CONFIG_DIR
from tray_transport.ros.action_client import ThreadSafeActionClient
from tray_transport.ros.conversions import nanoseconds_to_time, trajectory_from_msg
from tray_transport.ros.driver_client import DriverClient, call_service

START, GOAL = (0.75, 0.30, 0.20), (0.15, 0.80, 0.20)  # m in `base`: the paper's transport
DEADLINE = 180.0
Outcome = ExecuteTransport.Result


@pytest.fixture(scope="module")
def cell(tmp_path_factory):
    driver = NodeProcess.module("tray_transport.ros.mock_ur5e_driver_node")
    planner = NodeProcess.module(
        "tray_transport.ros.planner_node",
        "--ros-args",
        "--params-file",
        str(CONFIG_DIR / "planner.yaml"),
        "-p",
        f"models_dir:={tmp_path_factory.mktemp('models')}",
    )
    executor = NodeProcess.module(
        "tray_transport.ros.transport_executor_node",
        "--ros-args",
        "--params-file",
        str(CONFIG_DIR / "transport_executor.yaml"),
    )
    driver.wait_for_line("mock ur5e driver up", timeout=60)
    planner.wait_for_line("serving /plan_transport", timeout=60)
    executor.wait_for_line("transport executor up", timeout=60)
    yield driver, planner, executor
    print("\n".join(executor.lines[-40:] + driver.lines[-20:]))  # shown with a failure
    for process in (executor, planner, driver):
        assert process.stop() == 0, "a node did not exit cleanly on SIGINT"


@pytest.fixture(scope="module")
def client(cell, ros_node):
    client = DriverClient(ros_node, keep_history=True)
    client.wait_for_joint_state(timeout=60)
    return client


@pytest.fixture(scope="module")
def action(client):
    action = ThreadSafeActionClient(client.node, ExecuteTransport, "/execute_transport")
    assert action.wait_for_server(timeout_sec=60)
    return action


def wait(future, what, deadline=DEADLINE):
    end = time.monotonic() + deadline
    while not future.done():
        assert time.monotonic() < end, f"no {what} within {deadline} s"
        time.sleep(0.01)
    return future.result()


def pose(position, frame="base") -> PoseStamped:
    stamped = PoseStamped()
    stamped.header.frame_id = frame
    stamped.pose.position = Point(x=float(position[0]), y=float(position[1]), z=float(position[2]))
    stamped.pose.orientation.w = 1.0
    return stamped


def cube() -> TransportObject:
    return TransportObject(name="cube", material="PLA", centroid=Point(z=0.025), mass=0.05, mu_s=0.21)


def transport_goal(goal_position, start_position=None, **fields) -> ExecuteTransport.Goal:
    goal = ExecuteTransport.Goal(goal=pose(goal_position), friction_model="coulomb", objects=[cube()])
    if start_position is None:
        goal.start_from_current_state = True
    else:
        goal.start = pose(start_position)
    for name, value in fields.items():
        setattr(goal, name, value)
    return goal


def run(action, goal, on_feedback=None):
    feedback = []

    def keep(message):
        feedback.append(message.feedback)
        if on_feedback:
            on_feedback(message.feedback)

    handle = wait(action.send_goal_async(goal, feedback_callback=keep), "goal response", 60)
    assert handle.accepted
    return handle, handle.get_result_async(), feedback


def tray_position(client) -> np.ndarray:
    return TrayRobot().tray_pose(client.wait_for_joint_state(), "base")[:3, 3]


def at_rest(client, settle=0.3):
    """Wait until the states received cover `settle` s of an arm at rest (the test's node may lag the driver)."""
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        latest_ns = client.record.latest()[0]
        stamps, _, velocities = client.record.between(latest_ns - int(settle * 1e9), latest_ns)
        if len(stamps) > 10 and not np.any(velocities):
            return
        time.sleep(0.05)
    pytest.fail("the arm did not come to rest")


def slip_at(onset_ns: int, name: str) -> SlipEvent:
    event = SlipEvent(object_name=name, material="PLA", mu_s=0.21)
    event.header.stamp = event.onset_time = nanoseconds_to_time(onset_ns)
    return event


def test_a_transport_is_planned_executed_and_reported_with_the_slips_of_its_window(client, action):
    # The arm starts at the paper's start pose (the driver's initial positions).
    np.testing.assert_allclose(tray_position(client), START, atol=1e-3)
    slips = client.node.create_publisher(SlipEvent, "/slip_events", QoSProfile(depth=10))
    published = {}

    def inject(feedback):
        # Once the arm moves: one onset inside the execution's window, one before it started.
        if feedback.phase == ExecuteTransport.Feedback.PHASE_EXECUTING and not published:
            now = client.node.get_clock().now().nanoseconds
            published["inside"], published["before"] = now, now - int(30e9)
            slips.publish(slip_at(published["inside"], "inside"))
            slips.publish(slip_at(published["before"], "before"))

    handle, result, feedback = run(action, transport_goal(GOAL, START, duration=1.5), inject)
    answer = wait(result, "result")
    outcome = answer.result
    assert answer.status == GoalStatus.STATUS_SUCCEEDED, outcome.message
    assert outcome.success and outcome.outcome == Outcome.OUTCOME_SUCCEEDED
    assert outcome.controller_error_code == 0
    assert outcome.duration == pytest.approx(1.5, abs=0.05) and outcome.planning_time > 0.0
    assert outcome.friction_model_name == "coulomb" and outcome.friction_model_version == 0
    # The arm is where the trajectory it reports ends, at rest.
    plan = trajectory_from_msg(outcome.trajectory)
    at_rest(client)
    np.testing.assert_allclose(client.wait_for_joint_state(), plan.positions[-1], atol=1e-9)
    np.testing.assert_allclose(tray_position(client), GOAL, atol=1e-3)
    # The slips: the one inside the window, not the one before it.
    assert [s.object_name for s in outcome.slips] == ["inside"]
    phases = [f.phase for f in feedback]
    for phase in ("PHASE_PLANNING", "PHASE_EXECUTING", "PHASE_SETTLING"):
        assert getattr(ExecuteTransport.Feedback, phase) in phases, (phase, sorted(set(phases)))
    assert feedback[-1].fraction_done == 1.0 and feedback[-1].slips_heard == 1
    fractions = [f.fraction_done for f in feedback]
    assert fractions == sorted(fractions) and 0.0 < max(f for f in fractions if f < 1.0)
    # The objects were announced, latched: a subscriber that comes later receives them.
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    objects = Topic(client.node, TrayObjects, "/tray_objects", latched)
    objects.wait_for(lambda: objects.messages, timeout=30)
    assert [o.name for o in objects.messages[-1].objects] == ["cube"]
    objects.close()


@pytest.mark.parametrize(
    "case, outcome, words",
    [
        ("unknown frame", Outcome.OUTCOME_INVALID_GOAL, "unknown goal frame 'world'"),
        ("unreachable goal", Outcome.OUTCOME_PLANNING_FAILED, "goal pose"),
        ("not at the start", Outcome.OUTCOME_START_MISMATCH, "mm"),
    ],
)
def test_a_goal_that_cannot_run_ends_with_its_outcome_and_nothing_moves(client, action, case, outcome, words):
    q_before = client.wait_for_joint_state()
    here = tray_position(client)
    if case == "unknown frame":
        goal = transport_goal(START)
        goal.goal.header.frame_id = "world"
    elif case == "unreachable goal":
        goal = transport_goal((5.0, 0.0, 0.2), here)
    else:
        goal = transport_goal(START, here + [0.1, 0.0, 0.0])
    _, result, _ = run(action, goal)
    answer = wait(result, "result")
    assert answer.status == GoalStatus.STATUS_ABORTED
    assert answer.result.outcome == outcome and not answer.result.success
    assert words in answer.result.message
    assert len(answer.result.trajectory.points) == 0
    np.testing.assert_allclose(client.wait_for_joint_state(), q_before, atol=1e-12)


def test_cancel_while_planning_abandons_the_plan_and_nothing_moves(client, action):
    q_before = client.wait_for_joint_state()
    here = tray_position(client)
    canceled = {}

    def cancel_when_planning(feedback):
        if feedback.phase == ExecuteTransport.Feedback.PHASE_PLANNING and not canceled:
            canceled["future"] = handle.cancel_goal_async()

    target = START if np.linalg.norm(here - np.array(GOAL)) < 1e-2 else GOAL
    goal = transport_goal(target, here)  # time-optimal: planning takes a while
    handle = None
    future = action.send_goal_async(goal, feedback_callback=lambda m: handle and cancel_when_planning(m.feedback))
    handle = wait(future, "goal response", 60)
    answer = wait(handle.get_result_async(), "result")
    assert answer.status == GoalStatus.STATUS_CANCELED
    assert answer.result.outcome == Outcome.OUTCOME_CANCELED
    assert "while planning" in answer.result.message and "cannot be interrupted" in answer.result.message
    time.sleep(1.0)
    np.testing.assert_allclose(client.wait_for_joint_state(), q_before, atol=1e-12)


def test_cancel_while_executing_stops_the_arm_short_of_the_goal(client, action):
    here = tray_position(client)
    target = START if np.linalg.norm(here - np.array(GOAL)) < 1e-2 else GOAL
    canceled = {}

    def cancel_when_moving(feedback):
        if feedback.phase == ExecuteTransport.Feedback.PHASE_EXECUTING and feedback.fraction_done > 0.3:
            if not canceled:
                canceled["future"] = handle.cancel_goal_async()

    handle = None
    future = action.send_goal_async(
        transport_goal(target, here, duration=3.0),
        feedback_callback=lambda m: handle and cancel_when_moving(m.feedback),
    )
    handle = wait(future, "goal response", 60)
    answer = wait(handle.get_result_async(), "result")
    assert answer.status == GoalStatus.STATUS_CANCELED, answer.result.message
    assert answer.result.outcome == Outcome.OUTCOME_CANCELED
    assert "while executing" in answer.result.message and "stopped smoothly" in answer.result.message
    at_rest(client)
    position = tray_position(client)
    assert np.linalg.norm(position - np.array(target)) > 0.05, "the arm reached the goal: not stopped"
    assert np.linalg.norm(position - here) > 0.01, "the arm never moved"


def test_a_plan_the_controller_refuses_ends_controller_rejected(client, action):
    """The mock checks the executed motion against the friction cone of what is on its tray: a plan made
    with no friction model slides the cube, and the controller rejects it."""
    here = tray_position(client)
    target = START if np.linalg.norm(here - np.array(START)) > 0.1 else GOAL
    request = SetObjects.Request(objects=[cube()])
    assert call_service(client.node, SetObjects, "/mock/set_objects", request).success
    try:
        q_before = client.wait_for_joint_state()
        _, result, _ = run(action, transport_goal(target, here, friction_model="none"))
        answer = wait(result, "result")
    finally:
        call_service(client.node, SetObjects, "/mock/set_objects", SetObjects.Request(objects=[]))
    assert answer.result.outcome == Outcome.OUTCOME_CONTROLLER_REJECTED, answer.result.message
    assert "rejected" in answer.result.message
    assert len(answer.result.trajectory.points) > 0  # it was planned and sent
    np.testing.assert_allclose(client.wait_for_joint_state(), q_before, atol=1e-12)
