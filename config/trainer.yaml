# Parameters of trainer_node (logs slip_events, serves train_friction_model, publishes friction_model).
# Keyed /**: applies to the node whatever its name and namespace (`-r __ns:=/cell1`); topic names
# are relative, resolved in the node's namespace. Descriptions, ranges and which parameters are settable
# at run time: `ros2 param describe <node> <name>`, or the node's settings dataclass.
/**:
  ros__parameters:
    data_dir: ~/.ros/tray_transport     # slip_events.jsonl and models/<name>_v<N>.pt
    min_samples: 5                      # fewest slip events a model is trained on
    epochs: 1500                        # full-batch training epochs
    seed: 0                             # split, initialisation and dropout
    max_validation_rmse: 0.2            # models are published only if their validation RMSE of alpha is <= this
    # The published alpha is the safe one (learning.safe_alpha): beyond the fastest heard slip it falls
    # to its floor over safe_speed_margin m/s ('speed_limit'), or as a power-law lower bound ('power').
    safe_extrapolation: speed_limit
    safe_speed_margin: 0.1              # m/s
    # Which logged events models are trained on: all, collection (heard against a rehearsal of the trajectory)
    # or operation (heard against the motion model: the cell's own transports).
    train_on: all
    # Online refresh (learning.online_refresh): the latest model of each name is retrained, warm-started, once
    # refresh_after_events new events of its material are logged, and published only if it validates and is
    # no less conservative than the new events; off: models are trained only on request.
    online_refresh: false
    refresh_after_events: 10
    refresh_epochs: 300                 # of the warm-started training
    max_pending_events: 10000           # slip events held while the log cannot be written (full, read-only disk)
    retry_period: 1.0                   # s between tries to write the held events
    report_period: 1.0                  # s between /diagnostics reports
