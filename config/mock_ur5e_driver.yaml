# Parameters of mock_ur5e_driver_node (the stand-in for ur_robot_driver).
# Keyed /**: applies to the node whatever its name and namespace (`-r __ns:=/cell1`); topic names
# are relative, resolved in the node's namespace. Descriptions, ranges and which parameters are settable
# at run time: `ros2 param describe <node> <name>`, or the node's settings dataclass.
/**:
  ros__parameters:
    robot_config: ""            # empty: the package's config/ur5e.yaml
    publish_rate: 500.0         # Hz, as the UR e-Series controller
    # Reject trajectories whose motion as executed (from the arm's state at the takeover, 500 Hz
    # samples) leaves the position or velocity limits of config/ur5e.yaml or acceleration_limit.
    check_joint_limits: true
    # rad/s^2, every joint. UR publishes none; ~ what the shoulder's 150 N m gives the arm with the
    # tray (3.8 kg m^2 about the base axis). A velocity step counts as step / 2 ms.
    acceleration_limit: 40.0
    # Reject trajectories that break the Coulomb cone of an object on the simulated tray (500 Hz
    # samples of the executed motion). Read-only, like every safety parameter here: data
    # collection starts the driver with it false.
    reject_friction_violations: true
    friction_tolerance: 0.001   # m/s^2 of margin allowed below 0
    # The paper's start pose (0.75, 0.30, 0.20) m in `base`, tray level, elbow up (rad).
    initial_positions: [0.546285941063, -2.754598512938, -1.073191296564,
                        -0.884599170883, -1.570796326795, -2.117082267858]
    trajectory_topic: scaled_joint_trajectory_controller/joint_trajectory
    joint_states_topic: joint_states
    # control_msgs/action/FollowJointTrajectory, as ur_robot_driver (relative)
    follow_joint_trajectory_action: scaled_joint_trajectory_controller/follow_joint_trajectory
    action_monitor_rate: 20.0   # Hz of the action's feedback; tolerances are checked every 2 ms cycle
    # The smooth stop of a canceled goal (or one that broke its tolerances): bounds per joint
    stop_acceleration: 10.0     # rad/s^2 (at most acceleration_limit)
    stop_jerk: 200.0            # rad/s^3
    # Simulated disturbance (settable at run time): added to the measured joint positions
    position_disturbance: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    # The simulated workcell (tray physics and synthetic contact microphone)
    simulate_workcell: true
    audio_topic: mock/contact_mic
    audio_chunk_frames: 1024
    audio_seed: 0
    contact_mic_config: ""      # empty: the package's config/contact_mic.yaml
    physics_rate: 2000.0        # Hz
    kinetic_ratio: 0.8          # mu_k / mu_s
    vibration_normal_gain: 0.35 # g at 1 m/s: alpha_true(1 m/s) = 0.65
    vibration_tangential_gain: 0.0
    vibration_exponent: 1.5
    truth_rate: 50.0            # Hz of mock/object_truth
    # robot_description and tf_static (latched, once) and tf of the arm's links at this rate, as
    # robot_state_publisher beside ur_robot_driver
    tf_publish_rate: 50.0       # Hz
    # Simulated time: publish /clock and run faster than real time (other nodes: use_sim_time)
    fast_mode: false
    fast_mode_steps_per_tick: 10  # controller periods (2 ms) per 2 ms of wall time, at most
