# Parameters of transport_executor_node (serves execute_transport, tray_transport_interfaces/action/ExecuteTransport).
# Keyed /**: applies to the node whatever its name and namespace (`-r __ns:=/cell1`); names are relative,
# resolved in the node's namespace. Descriptions, ranges and which are settable at run time:
# `ros2 param describe <node> <name>`, or TransportExecutorSettings in the node's source.
/**:
  ros__parameters:
    robot_config: ""            # empty: the package's config/ur5e.yaml
    plan_service: plan_transport
    # The controller's action, as ur_robot_driver (the mock driver serves the same name)
    follow_joint_trajectory_action: scaled_joint_trajectory_controller/follow_joint_trajectory
    # Each accepted trajectory is announced here, for the slip detector (the action publishes it nowhere)
    detector_executions_topic: slip_detector/executions
    joint_states_topic: joint_states
    start_lead: 0.5             # s: a trajectory is stamped to start this long after it is sent
    start_position_tolerance: 0.002  # m: the tray's origin from the goal's start pose
    start_angle_tolerance: 0.01      # rad: the tray's orientation from the start pose
    rest_velocity: 0.001        # rad/s: at rest means every joint slower than this
    joint_state_timeout: 1.0    # s: an older joint state counts as none
    slip_latency: 0.5           # s after the trajectory's end during which slips are still collected
    planning_timeout: 120.0     # s without the planner's answer: OUTCOME_TIMED_OUT
    controller_timeout: 30.0    # s after the end without the controller's result: OUTCOME_TIMED_OUT
    feedback_rate: 10.0         # Hz
