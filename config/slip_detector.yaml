# Parameters of slip_detector_node (hears slips on the contact microphone, publishes slip_events).
# Keyed /**: applies to the node whatever its name and namespace (`-r __ns:=/cell1`); topic names
# are relative, resolved in the node's namespace. Descriptions, ranges and which parameters are settable
# at run time: `ros2 param describe <node> <name>`, or the node's settings dataclass.
/**:
  ros__parameters:
    audio_topic: audio/contact_mic     # AudioChunk from mic_capture_node
    trajectory_topic: scaled_joint_trajectory_controller/joint_trajectory   # as ur_robot_driver
    execution_topic: ~/executions       # trajectories sent through the action, announced by their sender
    sample_rate: 44100                  # Hz expected of the microphone
    channels: 0                         # expected channel count (0: any; the first is used)
    recent_audio_s: 9.0                 # s of the newest audio kept for executions registered late, 1-60
    max_execution_s: 30.0               # s: longer executions are not listened to, 0.1-600
    slip_event_history: 1000            # events kept (transient local) for a trainer that restarts
    report_period: 1.0                  # s between /diagnostics reports of what is heard
    threshold_margin: 1.0               # z units above the largest calibration score
    data_dir: ~/.ros/tray_transport/noise   # noise references and calibration executions
    max_calibration_executions: 400     # object-free executions kept for the motion calibration (the newest)
    robot_config: ""                    # empty: the package's config/ur5e.yaml
    # The object on the tray (settable at run time: ros2 param set /slip_detector mu_s 0.17)
    object_name: object
    material: ""
    mu_s: 0.21
