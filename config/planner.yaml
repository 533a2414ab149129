# Parameters of planner_node (plan_transport). The planner's settings, with their descriptions,
# ranges and defaults, are the fields of tray_transport.planning.settings.PlannerSettings: planner_node
# declares every one of them (range-checked; settable at run time, taken from the next request, except
# check_rate) and this file only overrides.
# Keyed /**: applies to the node whatever its name and namespace (`-r __ns:=/cell1`); topic names
# are relative, resolved in the node's namespace. Descriptions, ranges and which parameters are settable
# at run time: `ros2 param describe <node> <name>`, or the node's settings dataclass.
/**:
  ros__parameters:
    robot_config: ""            # empty: the package's config/ur5e.yaml
    # Friction model weights are read only from regular files under this directory: the
    # trainer's <data_dir>/models ("~" is expanded).
    models_dir: ~/.ros/tray_transport/models
    joint_states_topic: joint_states
    joint_state_timeout: 0.5    # s: start from the current state only if joint_states is this fresh
    default_friction_model: coulomb   # for requests that leave friction_model empty (never none)
    # Start IK preference before any joint_states: the paper's start pose, elbow up (rad).
    ik_seed: [0.546285941063, -2.754598512938, -1.073191296564,
              -0.884599170883, -1.570796326795, -2.117082267858]
    horizon: 32                 # H (the paper: 32)
    initial_t_step: 0.25        # s, upper end of the t_step search (the paper: 0.25)
    t_step_tolerance: 5.0e-05   # s, the search stops below this change (the paper: 50 us)
    acceleration_limit: 10.0    # rad/s^2; UR publishes none, MoveIt's UR config uses 5.0
    jerk_limit: 100.0           # rad/s^3
    velocity_scale: 1.0         # of the URDF limits (pi rad/s on every UR5e joint)
    interior_points: 1          # friction constraint points inside each step
    friction_buffer: 0.02       # m/s^2 asked of the linearised cone
    lift_off_epsilon: 0.5       # m/s^2, lower bound on a.n
    penalty: 100.0              # exact-penalty weight per m/s^2 of friction violation
    proximal_weight: 1.0        # and its floor
    proximal_shrink: 0.5        # its factor after a full QP step
    proximal_growth: 1.5        # after a step shortened to fraction f: factor growth / f
    max_sqp_iterations: 15
    search_jerk_weight: 1.0
    polish_iterations: 8
    max_verification_rounds: 4
    check_rate: 500.0           # Hz: the controller's rate, at which the result is verified
    max_planning_time: 10.0     # s; then the fastest feasible trajectory found, flagged not time-optimal
    infeasible_slack_iterations: 2   # QPs in a row needing more slack than one friction buffer: infeasible
    infeasible_slack_at_once: 10.0   # one QP needing more than this many buffers of slack: infeasible
    qp_equilibration_iterations: 5   # ProxSuite's Ruiz equilibration passes per QP
    working_band: 0.15
    friction_band_unit: 1.0     # m/s^2
