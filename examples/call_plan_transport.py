"""Ask a running planner_node for a transport over ROS 2 (after ros2/examples' minimal_client).

Start the mock driver (the arm, on /joint_states) and the planner, each in its own shell:

    .venv/bin/mock_ur5e_driver_node
    .venv/bin/planner_node --ros-args --params-file config/planner.yaml
    .venv/bin/python examples/call_plan_transport.py

From the arm's current joint state to the tray level at the paper's goal, a PLA cube on it,
Coulomb friction. The nodes and this script share one ROS environment (ROS_DOMAIN_ID, ...).
"""

import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from tray_transport_interfaces.msg import TransportObject
from tray_transport_interfaces.srv import PlanTransport


def main(args=None) -> int:
    rclpy.init(args=args)
    try:
        node = rclpy.create_node("plan_transport_client")
        client = node.create_client(PlanTransport, "/plan_transport")

        request = PlanTransport.Request()
        request.start_from_current_state = True  # from the latest /joint_states; `start` is ignored
        request.goal.header.frame_id = "base"  # the UR controller's base frame
        position = request.goal.pose.position
        position.x, position.y, position.z = 0.15, 0.80, 0.20  # m
        request.goal.pose.orientation.w = 1.0  # the tray level
        cube = TransportObject(name="cube", material="PLA", mass=0.05, mu_s=0.21)
        cube.centroid.z = 0.025  # m above the tray's centre (`tray` frame)
        request.objects = [cube]
        request.friction_model = "coulomb"  # duration 0: the fastest; max_planning_time 0: the node's

        while not client.wait_for_service(timeout_sec=1.0):
            node.get_logger().info("service not available, waiting again...")
        future = client.call_async(request)
        rclpy.spin_until_future_complete(node, future)
        response = future.result()
        if not response.success:
            print(f"refused: {response.message}", file=sys.stderr)
            return 1
        # The trajectory is for /scaled_joint_trajectory_controller/joint_trajectory; stamp it and publish it there.
        end = response.trajectory.points[-1].time_from_start
        print(f"duration: {response.duration:.6f} s")
        print(f"last point at: {end.sec + end.nanosec * 1e-9:.6f} s, {len(response.trajectory.points)} points")
        print(f"planning time: {response.planning_time:.3f} s")
        print(f"min friction margin: {response.min_friction_margin:.6f} m/s^2")
    except (KeyboardInterrupt, ExternalShutdownException):
        return 1
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
