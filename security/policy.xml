<?xml version="1.0" encoding="UTF-8"?>
<!--
  Access-control policy of the tray_transport nodes, in SROS2's policy format (version 0.2.0),
  so that security/make_keystore.py (openssl only) and, on a native install, sros2
  (`ros2 security create_permission KEYSTORE ENCLAVE security/policy.xml`) make the same grants.

  One enclave per node: each node starts with its ROS argument `enclave` set to the path
  (see security/README.md).
  Names are fully qualified ROS names. DDS names: topic /x -> rt/x; a served service /s ->
  subscribe rq/sRequest, publish rr/sReply; a called service the other way round; an action /a
  executed (served) or called: as sros2, its services /a/_action/{send_goal,cancel_goal,get_result}
  and its topics /a/_action/{feedback,status}, served or called likewise.
  Only the planner enclave may publish the controller's trajectory topic; the driver and the
  slip detector subscribe to it. /friction_model has two publishers: the trainer (learned models)
  and the mock driver (the simulator's own law, 'sim_truth'; a real driver has none). Every node also publishes /rosout and /parameter_events and
  serves its parameter and type-description services (`ros2 param` from the operator enclave).
  Topics are those of tray_transport/ros/*_node.py and config/*.yaml (test/system/test_security.py
  checks them against the sources).

  Namespaces: the nodes' names are relative, and these grants are for the nodes in the root
  namespace. A cell started under a namespace (`-r __ns:=/cell1`) uses /cell1/joint_states,
  /cell1/plan_transport, /cell1/planner/set_parameters, ...: its enclaves need a copy of this file
  in which every <topic>, <service> and <action> name is prefixed with the namespace, except the global
  /rosout, /parameter_events, /diagnostics and /clock, and every profile's ns is the namespace;
  give each cell enclaves of its own (e.g. /cell1/tray_transport/planner_node) and pass the copy
  to make_keystore.py as its policy argument, so that one cell's grants do not open another cell's names.
-->
<policy version="0.2.0">
  <enclaves>
    <enclave path="/tray_transport/planner_node">
      <profiles>
        <profile ns="/" node="planner">
          <topics publish="ALLOW">
            <topic>/markers</topic>
            <topic>/scaled_joint_trajectory_controller/joint_trajectory</topic>
            <topic>/rosout</topic>
            <topic>/parameter_events</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>/joint_states</topic>
            <topic>/friction_model</topic>
            <topic>/clock</topic>
          </topics>
          <services reply="ALLOW">
            <service>/plan_transport</service>
            <service>/planner/describe_parameters</service>
            <service>/planner/get_parameter_types</service>
            <service>/planner/get_parameters</service>
            <service>/planner/get_type_description</service>
            <service>/planner/list_parameters</service>
            <service>/planner/set_parameters</service>
            <service>/planner/set_parameters_atomically</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/tray_transport/mock_ur5e_driver_node">
      <profiles>
        <profile ns="/" node="mock_ur5e_driver">
          <topics publish="ALLOW">
            <topic>/robot_description</topic>
            <topic>/tf</topic>
            <topic>/tf_static</topic>
            <topic>/markers</topic>
            <topic>/joint_states</topic>
            <topic>/clock</topic>
            <topic>/mock/contact_mic</topic>
            <topic>/mock/object_truth</topic>
            <topic>/mock/slip_onsets</topic>
            <topic>/friction_model</topic>
            <topic>/rosout</topic>
            <topic>/parameter_events</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>/scaled_joint_trajectory_controller/joint_trajectory</topic>
          </topics>
          <actions execute="ALLOW">
            <action>/scaled_joint_trajectory_controller/follow_joint_trajectory</action>
          </actions>
          <services reply="ALLOW">
            <service>/mock/set_objects</service>
            <service>/mock/reset_objects</service>
            <service>/mock_ur5e_driver/describe_parameters</service>
            <service>/mock_ur5e_driver/get_parameter_types</service>
            <service>/mock_ur5e_driver/get_parameters</service>
            <service>/mock_ur5e_driver/get_type_description</service>
            <service>/mock_ur5e_driver/list_parameters</service>
            <service>/mock_ur5e_driver/set_parameters</service>
            <service>/mock_ur5e_driver/set_parameters_atomically</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/tray_transport/slip_detector_node">
      <profiles>
        <profile ns="/" node="slip_detector">
          <topics publish="ALLOW">
            <topic>/markers</topic>
            <topic>/slip_events</topic>
            <topic>/diagnostics</topic>
            <topic>/rosout</topic>
            <topic>/parameter_events</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>/audio/contact_mic</topic>
            <topic>/mock/contact_mic</topic>
            <topic>/joint_states</topic>
            <topic>/scaled_joint_trajectory_controller/joint_trajectory</topic>
            <topic>/slip_detector/executions</topic>
            <topic>/tray_objects</topic>
            <topic>/clock</topic>
          </topics>
          <services reply="ALLOW">
            <service>/slip_detector/calibrate</service>
            <service>/slip_detector/describe_parameters</service>
            <service>/slip_detector/get_parameter_types</service>
            <service>/slip_detector/get_parameters</service>
            <service>/slip_detector/get_type_description</service>
            <service>/slip_detector/list_parameters</service>
            <service>/slip_detector/set_parameters</service>
            <service>/slip_detector/set_parameters_atomically</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/tray_transport/trainer_node">
      <profiles>
        <profile ns="/" node="trainer">
          <topics publish="ALLOW">
            <topic>/friction_model</topic>
            <topic>/diagnostics</topic>
            <topic>/rosout</topic>
            <topic>/parameter_events</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>/slip_events</topic>
            <topic>/clock</topic>
          </topics>
          <services reply="ALLOW">
            <service>/train_friction_model</service>
            <service>/trainer/describe_parameters</service>
            <service>/trainer/get_parameter_types</service>
            <service>/trainer/get_parameters</service>
            <service>/trainer/get_type_description</service>
            <service>/trainer/list_parameters</service>
            <service>/trainer/set_parameters</service>
            <service>/trainer/set_parameters_atomically</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/tray_transport/mic_capture_node">
      <profiles>
        <profile ns="/" node="mic_capture">
          <topics publish="ALLOW">
            <topic>/audio/contact_mic</topic>
            <topic>/diagnostics</topic>
            <topic>/rosout</topic>
            <topic>/parameter_events</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>/mock/contact_mic</topic>
            <topic>/clock</topic>
          </topics>
          <services reply="ALLOW">
            <service>/mic_capture/record</service>
            <service>/mic_capture/describe_parameters</service>
            <service>/mic_capture/get_parameter_types</service>
            <service>/mic_capture/get_parameters</service>
            <service>/mic_capture/get_type_description</service>
            <service>/mic_capture/list_parameters</service>
            <service>/mic_capture/set_parameters</service>
            <service>/mic_capture/set_parameters_atomically</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/tray_transport/transport_executor_node">
      <!-- Plans with /plan_transport, executes through the controller's FollowJointTrajectory,
           announces the objects on /tray_objects and collects /slip_events. -->
      <profiles>
        <profile ns="/" node="transport_executor">
          <topics publish="ALLOW">
            <topic>/tray_objects</topic>
            <topic>/slip_detector/executions</topic>
            <topic>/rosout</topic>
            <topic>/parameter_events</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>/joint_states</topic>
            <topic>/slip_events</topic>
            <topic>/clock</topic>
          </topics>
          <actions execute="ALLOW">
            <action>/execute_transport</action>
          </actions>
          <actions call="ALLOW">
            <action>/scaled_joint_trajectory_controller/follow_joint_trajectory</action>
          </actions>
          <services request="ALLOW">
            <service>/plan_transport</service>
          </services>
          <services reply="ALLOW">
            <service>/transport_executor/describe_parameters</service>
            <service>/transport_executor/get_parameter_types</service>
            <service>/transport_executor/get_parameters</service>
            <service>/transport_executor/get_type_description</service>
            <service>/transport_executor/list_parameters</service>
            <service>/transport_executor/set_parameters</service>
            <service>/transport_executor/set_parameters_atomically</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/tray_transport/view_node">
      <!-- The web view: reads what it draws, publishes nothing of the cell's. -->
      <profiles>
        <profile ns="/" node="view">
          <topics publish="ALLOW">
            <topic>/rosout</topic>
            <topic>/parameter_events</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>/tf</topic>
            <topic>/markers</topic>
            <topic>/audio/contact_mic</topic>
            <topic>/slip_events</topic>
            <topic>/friction_model</topic>
            <topic>/tray_objects</topic>
            <topic>/scaled_joint_trajectory_controller/joint_trajectory</topic>
            <topic>/slip_detector/executions</topic>
            <topic>/clock</topic>
          </topics>
          <services reply="ALLOW">
            <service>/view/describe_parameters</service>
            <service>/view/get_parameter_types</service>
            <service>/view/get_parameters</service>
            <service>/view/get_type_description</service>
            <service>/view/list_parameters</service>
            <service>/view/set_parameters</service>
            <service>/view/set_parameters_atomically</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/tray_transport/operator">
      <!-- Tools a person runs (service calls, ros2 param, monitoring): calls every service,
           reads every topic, and publishes no command. -->
      <profiles>
        <profile ns="/" node="operator">
          <topics publish="ALLOW">
            <topic>/rosout</topic>
            <topic>/parameter_events</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>/robot_description</topic>
            <topic>/tf</topic>
            <topic>/tf_static</topic>
            <topic>/markers</topic>
            <topic>/joint_states</topic>
            <topic>/scaled_joint_trajectory_controller/joint_trajectory</topic>
            <topic>/friction_model</topic>
            <topic>/slip_events</topic>
            <topic>/audio/contact_mic</topic>
            <topic>/mock/contact_mic</topic>
            <topic>/mock/object_truth</topic>
            <topic>/mock/slip_onsets</topic>
            <topic>/tray_objects</topic>
            <topic>/slip_detector/executions</topic>
            <topic>/diagnostics</topic>
            <topic>/clock</topic>
            <topic>/rosout</topic>
            <topic>/parameter_events</topic>
          </topics>
          <actions call="ALLOW">
            <action>/execute_transport</action>
          </actions>
          <services request="ALLOW">
            <service>/plan_transport</service>
            <service>/train_friction_model</service>
            <service>/slip_detector/calibrate</service>
            <service>/mock/set_objects</service>
            <service>/mock/reset_objects</service>
            <service>/mic_capture/record</service>
            <service>/planner/get_parameters</service>
            <service>/planner/list_parameters</service>
            <service>/planner/describe_parameters</service>
            <service>/mock_ur5e_driver/get_parameters</service>
            <service>/mock_ur5e_driver/list_parameters</service>
            <service>/mock_ur5e_driver/describe_parameters</service>
            <service>/mock_ur5e_driver/set_parameters</service>
            <service>/slip_detector/get_parameters</service>
            <service>/slip_detector/list_parameters</service>
            <service>/slip_detector/describe_parameters</service>
            <service>/slip_detector/set_parameters</service>
            <service>/trainer/get_parameters</service>
            <service>/trainer/list_parameters</service>
            <service>/trainer/describe_parameters</service>
            <service>/mic_capture/get_parameters</service>
            <service>/mic_capture/list_parameters</service>
            <service>/mic_capture/describe_parameters</service>
            <service>/mic_capture/set_parameters</service>
            <service>/transport_executor/get_parameters</service>
            <service>/transport_executor/list_parameters</service>
            <service>/transport_executor/describe_parameters</service>
            <service>/transport_executor/set_parameters</service>
          </services>
        </profile>
      </profiles>
    </enclave>
  </enclaves>
</policy>
