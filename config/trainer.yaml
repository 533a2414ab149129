# Parameters of trainer_node (logs /slip_events, serves /train_friction_model, publishes /friction_model).
trainer:
  ros__parameters:
    data_dir: ~/.ros/tray_transport     # slip_events.jsonl and models/<name>_v<N>.pt
    min_samples: 5                      # fewest slip events a model is trained on
    epochs: 1500                        # full-batch training epochs
    seed: 0                             # split, initialisation and dropout
