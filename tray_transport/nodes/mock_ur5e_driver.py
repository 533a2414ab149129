"""mock_ur5e_driver_node: stands in for ur_robot_driver in tests and in the simulated workcell.

Speaks the driver's topic interface: publishes sensor_msgs/JointState on /joint_states at the
controller rate (500 Hz) and executes trajectory_msgs/JointTrajectory received on
/scaled_joint_trajectory_controller/joint_trajectory with the joint trajectory controller's
checks and interpolation. A rejected trajectory is logged with its reason; the arm stays put.
"""

from __future__ import annotations

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from tray_transport.description import DEFAULT_ROBOT_CONFIG, PAPER_START_POSITIONS, RobotConfig
from tray_transport.mock_arm import MockArm
from tray_transport.nodes.conversions import nanoseconds_to_time, time_to_nanoseconds, trajectory_from_msg
from tray_transport.nodes.runner import run_node
from tray_transport.trajectory import TrajectoryRejected



class MockUR5eDriver(Node):
    def __init__(self):
        super().__init__("mock_ur5e_driver")
        self.declare_parameter(
            "robot_config", "", ParameterDescriptor(description="Robot config YAML; empty: the package's ur5e.yaml", read_only=True)
        )
        self.declare_parameter(
            "initial_positions",
            list(PAPER_START_POSITIONS),
            ParameterDescriptor(description="Joint positions at start-up, rad, in joint_names order", read_only=True),
        )
        self.declare_parameter(
            "publish_rate", 500.0, ParameterDescriptor(description="/joint_states rate, Hz (UR e-Series: 500)", read_only=True)
        )
        self.declare_parameter(
            "check_joint_limits",
            True,
            ParameterDescriptor(description="Reject trajectories whose interpolation leaves the joint limits", read_only=True),
        )
        self.declare_parameter(
            "trajectory_topic",
            "/scaled_joint_trajectory_controller/joint_trajectory",
            ParameterDescriptor(description="Topic of fire-and-forget trajectories, as ur_robot_driver", read_only=True),
        )
        self.declare_parameter(
            "joint_states_topic", "/joint_states", ParameterDescriptor(description="Joint state topic", read_only=True)
        )

        config_path = self.get_parameter("robot_config").value or DEFAULT_ROBOT_CONFIG
        config = RobotConfig.load(config_path)
        limits = (config.position_lower, config.position_upper, config.velocity_limit)
        if not self.get_parameter("check_joint_limits").value:
            limits = (None, None, None)
        self.arm = MockArm(config.joint_names, self.get_parameter("initial_positions").value, *limits)

        # Times handed to the arm are seconds since this epoch, so float64 keeps ns resolution.
        self._epoch_ns = self.get_clock().now().nanoseconds
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self._state_pub = self.create_publisher(JointState, self.get_parameter("joint_states_topic").value, reliable)
        self.create_subscription(
            JointTrajectory, self.get_parameter("trajectory_topic").value, self._on_trajectory, reliable
        )
        period = 1.0 / float(self.get_parameter("publish_rate").value)
        self.create_timer(period, self._publish_state)
        self.get_logger().info(
            f"mock {config.name} driver up: /joint_states at {1.0 / period:.0f} Hz, "
            f"trajectories on {self.get_parameter('trajectory_topic').value}"
        )

    def _seconds(self, nanoseconds: int) -> float:
        return (nanoseconds - self._epoch_ns) * 1e-9

    def _on_trajectory(self, msg: JointTrajectory) -> None:
        now_ns = self.get_clock().now().nanoseconds
        stamp_ns = time_to_nanoseconds(msg.header.stamp)
        start_ns = stamp_ns if stamp_ns > 0 else now_ns
        try:
            trajectory = trajectory_from_msg(msg)
            self.arm.submit(trajectory, self._seconds(start_ns), self._seconds(now_ns))
        except TrajectoryRejected as rejection:
            self.get_logger().error(f"trajectory rejected: {rejection}")
            return
        self.get_logger().info(
            f"executing a trajectory of {len(msg.points)} points over {trajectory.duration:.3f} s, "
            f"starting in {(start_ns - now_ns) * 1e-9:+.3f} s"
        )

    def _publish_state(self) -> None:
        now_ns = self.get_clock().now().nanoseconds
        q, qd, _ = self.arm.report(self._seconds(now_ns))
        msg = JointState()
        msg.header.stamp = nanoseconds_to_time(now_ns)
        msg.name = list(self.arm.joint_names)
        msg.position = q.tolist()
        msg.velocity = qd.tolist()
        self._state_pub.publish(msg)


def main(args=None):
    run_node(MockUR5eDriver, args)


if __name__ == "__main__":
    main()
