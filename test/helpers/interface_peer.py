"""A peer process for the interface round-trip tests.

python -m helpers.interface_peer slip-publisher   publishes a known SlipEvent at 10 Hz
python -m helpers.interface_peer plan-server      serves /plan_transport, echoing the request
"""

import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectoryPoint
from tray_transport_interfaces.msg import SlipEvent
from tray_transport_interfaces.srv import PlanTransport

UR_JOINTS = [
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
]


class SlipPublisher(Node):
    def __init__(self):
        super().__init__("slip_publisher")
        self.pub = self.create_publisher(
            SlipEvent, "/slip_events", QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        )
        self.create_timer(0.1, self.publish)

    def publish(self):
        event = SlipEvent()
        event.header.stamp.sec, event.header.stamp.nanosec = 12, 500_000_000
        event.header.frame_id = "base"
        event.onset_time.sec, event.onset_time.nanosec = 12, 499_000_000
        event.joint_state = JointState(name=UR_JOINTS, position=[0.1, -1.0, 1.2, -0.5, -1.57, 0.3], velocity=[0.0] * 6)
        event.tray_linear_velocity.x, event.tray_linear_velocity.y = 0.3, -0.3
        event.tray_linear_acceleration.x = 2.5
        event.speed, event.acceleration, event.score = 0.42426, 2.5, 7.5
        event.object_name, event.material, event.mu_s = "cube", "PLA", 0.21
        event.alpha = 2.5 / (0.21 * 9.81)
        self.pub.publish(event)


class PlanServer(Node):
    def __init__(self):
        super().__init__("plan_server")
        self.create_service(PlanTransport, "/plan_transport", self.serve)

    def serve(self, request, response):
        response.success = True
        response.message = ",".join(f"{o.name}:{o.mu_s}" for o in request.objects) + f"|{request.friction_model}"
        response.duration = request.duration + 1.0
        response.trajectory.joint_names = UR_JOINTS
        goal = request.goal.pose.position
        response.trajectory.points = [JointTrajectoryPoint(positions=[goal.x, goal.y, goal.z, 0.0, 0.0, 0.0])]
        response.min_friction_margin = request.goal.pose.orientation.w
        return response


def main():
    rclpy.init()
    node = {"slip-publisher": SlipPublisher, "plan-server": PlanServer}[sys.argv[1]]()
    node.get_logger().info("peer ready")
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
