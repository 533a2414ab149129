"""DriverClient.send_goal_ahead: a goal the controller refuses is stamped again with twice the lead
and resent, up to goal_attempts in all (against the mock driver, an unsafe trajectory is refused at
every attempt: test_driver_client_action).

The test serves FollowJointTrajectory itself (a stand-in that refuses the first goals, as the
driver refuses one that arrives after its start), so the stamps it received can be compared with
the leads asked for.
"""

import threading

import numpy as np
import pytest
from control_msgs.action import FollowJointTrajectory
from rclpy.action import ActionServer, GoalResponse

from tray_transport.model.description import UR_JOINT_NAMES
from tray_transport.model.trajectory import minimum_jerk
from tray_transport.ros.conversions import time_to_nanoseconds, trajectory_to_msg
from tray_transport.ros.driver_client import DriverClient, ExecutionRefused
from tray_transport.ros.transport_client import FOLLOW_JOINT_TRAJECTORY

Q0 = np.array([1.46, -2.49, -1.75, -0.48, -1.57, -3.03])


class RefusesFirstGoals:
    """A FollowJointTrajectory server that refuses its first `refusals` goals and then accepts; it
    records each goal's stamp and the node's clock when the goal arrived (ns)."""

    def __init__(self, node, name: str, refusals: int):
        self.node, self.refusals = node, refusals
        self.received: list[tuple[int, int]] = []  # (stamp, arrival)
        self._lock = threading.Lock()
        self.server = ActionServer(
            node, FollowJointTrajectory, name, execute_callback=self._execute, goal_callback=self._on_goal
        )

    def _on_goal(self, goal: FollowJointTrajectory.Goal) -> GoalResponse:
        with self._lock:
            self.received.append(
                (time_to_nanoseconds(goal.trajectory.header.stamp), self.node.get_clock().now().nanoseconds)
            )
            return GoalResponse.REJECT if len(self.received) <= self.refusals else GoalResponse.ACCEPT

    def _execute(self, goal_handle):
        goal_handle.succeed()
        return FollowJointTrajectory.Result()


def test_a_refused_goal_is_resent_with_twice_the_lead(ros_node):
    server = RefusesFirstGoals(ros_node, "stand_in/follow_joint_trajectory", refusals=2)
    try:
        client = DriverClient(ros_node, follow_joint_trajectory="stand_in/follow_joint_trajectory", goal_attempts=3)
        msg = trajectory_to_msg(minimum_jerk(UR_JOINT_NAMES, Q0, Q0 + 0.1, 1.0))
        start_ns = client.send_goal_ahead(msg, start_in=0.5)
        assert len(server.received) == 3
        stamps = [stamp for stamp, _ in server.received]
        assert stamps[-1] == start_ns == time_to_nanoseconds(msg.header.stamp)
        # Each stamp is its lead ahead of the clock when it was sent (before it arrived): 0.5, 1 and 2 s.
        for (stamp, arrival), lead in zip(server.received, (0.5, 1.0, 2.0)):
            assert 0.0 <= (stamp - arrival) * 1e-9 <= lead
            assert (stamp - arrival) * 1e-9 > lead - 1.0  # sent at most 1 s before it arrived
        assert client.last_goal is not None and client.last_goal.accepted

        refusing = RefusesFirstGoals(ros_node, "stand_in/always_refuses", refusals=10)
        once = DriverClient(ros_node, follow_joint_trajectory="stand_in/always_refuses", goal_attempts=2)
        with pytest.raises(ExecutionRefused, match="2 time"):
            once.send_goal_ahead(msg, start_in=0.5)
        assert len(refusing.received) == 2
        refusing.server.destroy()
    finally:
        server.server.destroy()


def test_goal_attempts_must_be_positive(ros_node):
    with pytest.raises(ValueError, match="goal_attempts"):
        DriverClient(ros_node, follow_joint_trajectory=FOLLOW_JOINT_TRAJECTORY, goal_attempts=0)
