"""The action and message types of msg_defs/ work in rclpy: CDR round trips, action goals end to end.

control_msgs/FollowJointTrajectory and tf2_msgs/TFMessage are the venv's stand-ins for the
packages the registry lacks; tray_transport_interfaces/ExecuteTransport and TrayObjects are the
project's own. Each server below runs on a node of its own (its own executor); the client is the
test module's node; the goal, feedback and result go over loopback DDS.
"""

import time
from pathlib import Path

import pytest
import rclpy
from builtin_interfaces.msg import Duration, Time
from control_msgs.action import FollowJointTrajectory
from control_msgs.msg import JointComponentTolerance, JointTolerance
from geometry_msgs.msg import Point, TransformStamped
from rclpy.action import ActionClient, ActionServer
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from tf2_msgs.msg import TFMessage
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from tray_transport_interfaces.action import ExecuteTransport
from tray_transport_interfaces.msg import SlipEvent, TransportObject, TrayObjects

from tray_transport.ros.driver_client import spin_in_background

MSG_DIR = Path(__file__).resolve().parents[2] / "msg_defs" / "tray_transport_interfaces" / "msg"

UR_JOINTS = [
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
]
DEADLINE_S = 30.0


def two_point_trajectory() -> JointTrajectory:
    trajectory = JointTrajectory(joint_names=UR_JOINTS)
    trajectory.header.stamp = Time(sec=40, nanosec=500_000_000)
    trajectory.points = [
        JointTrajectoryPoint(
            positions=[0.0, -1.57, 1.57, -1.57, -1.57, 0.0], velocities=[0.0] * 6, time_from_start=Duration(sec=0)
        ),
        JointTrajectoryPoint(
            positions=[0.5, -1.2, 1.3, -1.6, -1.57, 0.1],
            velocities=[0.0] * 6,
            accelerations=[0.25] * 6,
            time_from_start=Duration(sec=1, nanosec=250_000_000),
        ),
    ]
    return trajectory


def tf_message() -> TFMessage:
    transform = TransformStamped(child_frame_id="tray")
    transform.header.frame_id, transform.header.stamp = "tool0", Time(sec=3, nanosec=7)
    transform.transform.translation.z = 0.042
    transform.transform.rotation.w = 1.0
    return TFMessage(transforms=[transform])


def tray_objects() -> TrayObjects:
    message = TrayObjects(
        objects=[
            TransportObject(
                name="cube", material="PLA", centroid=Point(x=0.01, y=-0.02, z=0.025), mass=0.05, mu_s=0.21
            ),
            TransportObject(name="coin", material="cupronickel", centroid=Point(z=0.001), mass=0.007, mu_s=0.3),
        ]
    )
    message.header.frame_id, message.header.stamp = "tray", Time(sec=5)
    return message


def wait_for(condition, what: str):
    deadline = time.monotonic() + DEADLINE_S
    while not condition():
        assert time.monotonic() < deadline, f"{what} within {DEADLINE_S} s"
        time.sleep(0.02)


def result_of(future, what: str):
    wait_for(future.done, what)
    return future.result()


@pytest.mark.parametrize(
    "message",
    [
        FollowJointTrajectory.Goal(
            trajectory=two_point_trajectory(),
            path_tolerance=[JointTolerance(name="elbow_joint", position=0.05, velocity=-1.0)],
            component_goal_tolerance=[
                JointComponentTolerance(joint_name="base", component=JointComponentTolerance.ROTATION, position=0.01)
            ],
            goal_time_tolerance=Duration(sec=0, nanosec=200_000_000),
        ),
        FollowJointTrajectory.Result(
            error_code=FollowJointTrajectory.Result.GOAL_TOLERANCE_VIOLATED,
            error_string="wrist_3_joint 0.02 rad from its goal",
        ),
        FollowJointTrajectory.Feedback(joint_names=UR_JOINTS, desired=two_point_trajectory().points[1]),
        tf_message(),
        tray_objects(),
        ExecuteTransport.Goal(
            objects=tray_objects().objects, friction_model="pla", duration=1.5, max_planning_time=2.0
        ),
        ExecuteTransport.Feedback(
            phase=ExecuteTransport.Feedback.PHASE_EXECUTING, elapsed=0.75, fraction_done=0.4, slips_heard=2
        ),
        ExecuteTransport.Result(
            success=False,
            outcome=ExecuteTransport.Result.OUTCOME_EXECUTION_ABORTED,
            controller_error_code=FollowJointTrajectory.Result.PATH_TOLERANCE_VIOLATED,
            trajectory=two_point_trajectory(),
            duration=1.25,
            slips=[SlipEvent(object_name="cube", speed=0.4, alpha=0.8)],
            friction_model_name="pla",
            friction_model_version=3,
        ),
    ],
    ids=lambda message: type(message).__name__,
)
def test_messages_round_trip_through_cdr(message):
    data = serialize_message(message)
    assert deserialize_message(data, type(message)) == message
    assert deserialize_message(data, type(message)) != type(message)()  # the values above are not the defaults


def test_tfmessage_cdr_is_read_and_written_alike_by_rosbags_for_jazzy():
    """rosbags reads the bytes with its own copy of the Jazzy definition, and rclpy reads what rosbags writes.

    (The bytes themselves may differ: rclpy leaves CDR's alignment padding uninitialised.)
    """
    store = get_typestore(Stores.ROS2_JAZZY)
    data = serialize_message(tf_message())
    decoded = store.deserialize_cdr(data, "tf2_msgs/msg/TFMessage")
    (transform,) = decoded.transforms
    assert (transform.header.frame_id, transform.child_frame_id) == ("tool0", "tray")
    assert (transform.header.stamp.sec, transform.header.stamp.nanosec) == (3, 7)
    assert (transform.transform.translation.z, transform.transform.rotation.w) == (0.042, 1.0)
    assert deserialize_message(bytes(store.serialize_cdr(decoded, "tf2_msgs/msg/TFMessage")), TFMessage) == tf_message()


def test_tray_objects_cdr_is_read_and_written_alike_by_rosbags_from_the_msg_file():
    """rosbags, given msg_defs' TrayObjects.msg text, reads rclpy's bytes; rclpy reads what rosbags writes."""
    store = get_typestore(Stores.ROS2_JAZZY)
    for name in ("TransportObject", "TrayObjects"):
        text = (MSG_DIR / f"{name}.msg").read_text(encoding="utf-8")
        store.register(get_types_from_msg(text, f"tray_transport_interfaces/msg/{name}"))
    data = serialize_message(tray_objects())
    decoded = store.deserialize_cdr(data, "tray_transport_interfaces/msg/TrayObjects")
    assert (decoded.header.frame_id, decoded.header.stamp.sec) == ("tray", 5)
    assert [(o.name, o.material, o.centroid.x, o.centroid.z, o.mass, o.mu_s) for o in decoded.objects] == [
        ("cube", "PLA", 0.01, 0.025, 0.05, 0.21),
        ("coin", "cupronickel", 0.0, 0.001, 0.007, 0.3),
    ]
    written = bytes(store.serialize_cdr(decoded, "tray_transport_interfaces/msg/TrayObjects"))
    assert deserialize_message(written, TrayObjects) == tray_objects()


@pytest.fixture
def server_node():
    node = rclpy.create_node("action_interfaces_server")
    executor, _ = spin_in_background(node)
    yield node
    executor.shutdown()
    node.destroy_node()


def serve(server_node, action_type, name, execute):
    """An ActionServer whose execute callback first waits for the client's feedback subscription."""
    feedback_topic = f"/{name}/_action/feedback"

    def execute_once_the_client_listens(goal_handle):
        wait_for(lambda: server_node.count_subscribers(feedback_topic) > 0, f"a subscriber on {feedback_topic}")
        return execute(goal_handle)

    return ActionServer(server_node, action_type, name, execute_callback=execute_once_the_client_listens)


def send(ros_node, action_type, name, goal):
    """Send `goal`; the goal handle, the result and the feedback messages received."""
    client = ActionClient(ros_node, action_type, name)
    try:
        assert client.wait_for_server(timeout_sec=DEADLINE_S), f"no {name} action server"
        feedback = []
        handle = result_of(
            client.send_goal_async(goal, feedback_callback=lambda f: feedback.append(f.feedback)),
            f"the {name} goal response",
        )
        assert handle.accepted
        result = result_of(handle.get_result_async(), f"the {name} result")
        wait_for(lambda: len(feedback) >= 3, f"3 {name} feedback messages")
        return result, feedback
    finally:
        client.destroy()


def test_follow_joint_trajectory_goal_feedback_and_abort(ros_node, server_node):
    goals = []

    def execute(goal_handle):
        goals.append(goal_handle.request)
        for point in goal_handle.request.trajectory.points + [goal_handle.request.trajectory.points[-1]]:
            goal_handle.publish_feedback(
                FollowJointTrajectory.Feedback(
                    joint_names=goal_handle.request.trajectory.joint_names, desired=point, actual=point
                )
            )
        goal_handle.abort()
        return FollowJointTrajectory.Result(
            error_code=FollowJointTrajectory.Result.PATH_TOLERANCE_VIOLATED,
            error_string="elbow_joint left its path tolerance by 0.01 rad",
        )

    server = serve(
        server_node, FollowJointTrajectory, "scaled_joint_trajectory_controller/follow_joint_trajectory", execute
    )
    goal = FollowJointTrajectory.Goal(
        trajectory=two_point_trajectory(),
        path_tolerance=[JointTolerance(name="elbow_joint", position=0.05)],
        goal_time_tolerance=Duration(nanosec=100_000_000),
    )
    try:
        response, feedback = send(
            ros_node, FollowJointTrajectory, "scaled_joint_trajectory_controller/follow_joint_trajectory", goal
        )
    finally:
        server.destroy()
    assert goals == [goal]
    assert response.status == 6  # action_msgs/GoalStatus STATUS_ABORTED
    assert response.result.error_code == -4 == FollowJointTrajectory.Result.PATH_TOLERANCE_VIOLATED
    assert response.result.error_string == "elbow_joint left its path tolerance by 0.01 rad"
    assert [list(f.desired.positions) for f in feedback] == [
        list(p.positions) for p in goal.trajectory.points + [goal.trajectory.points[-1]]
    ]
    assert all(list(f.joint_names) == UR_JOINTS for f in feedback)


def test_execute_transport_phases_slips_and_result(ros_node, server_node):
    goals = []
    phases = [
        (ExecuteTransport.Feedback.PHASE_PLANNING, 0.1, 0.0, 0),
        (ExecuteTransport.Feedback.PHASE_EXECUTING, 0.9, 0.5, 1),
        (ExecuteTransport.Feedback.PHASE_SETTLING, 1.9, 1.0, 2),
    ]
    slips = [
        SlipEvent(
            object_name="coin", material="cupronickel", mu_s=0.3, speed=0.35, acceleration=2.0, alpha=2.0 / (0.3 * 9.81)
        ),
        SlipEvent(
            object_name="cube", material="PLA", mu_s=0.21, speed=0.5, acceleration=1.9, alpha=1.9 / (0.21 * 9.81)
        ),
    ]

    def execute(goal_handle):
        goals.append(goal_handle.request)
        for phase, elapsed, fraction, heard in phases:
            goal_handle.publish_feedback(
                ExecuteTransport.Feedback(phase=phase, elapsed=elapsed, fraction_done=fraction, slips_heard=heard)
            )
        goal_handle.succeed()
        return ExecuteTransport.Result(
            success=True,
            outcome=ExecuteTransport.Result.OUTCOME_SUCCEEDED,
            message="executed in 1.25 s",
            trajectory=two_point_trajectory(),
            duration=1.25,
            planning_time=0.6,
            min_friction_margin=0.02,
            time_optimal=True,
            slips=slips,
            friction_model_name="pla",
            friction_model_version=3,
        )

    server = serve(server_node, ExecuteTransport, "execute_transport", execute)
    goal = ExecuteTransport.Goal(
        start_from_current_state=True,
        objects=tray_objects().objects,
        friction_model="learned",
        duration=0.0,
        max_planning_time=5.0,
    )
    goal.goal.header.frame_id = "base"
    goal.goal.pose.position.x, goal.goal.pose.orientation.w = 0.15, 1.0
    try:
        response, feedback = send(ros_node, ExecuteTransport, "execute_transport", goal)
    finally:
        server.destroy()
    assert goals == [goal]
    assert response.status == 4  # action_msgs/GoalStatus STATUS_SUCCEEDED
    result = response.result
    assert (result.success, result.outcome, result.controller_error_code) == (True, 0, 0)
    assert (result.friction_model_name, result.friction_model_version, result.time_optimal) == ("pla", 3, True)
    assert [(s.object_name, s.alpha) for s in result.slips] == [(s.object_name, s.alpha) for s in slips]
    assert result.trajectory == two_point_trajectory()
    assert [(f.phase, f.elapsed, f.fraction_done, f.slips_heard) for f in feedback] == phases
