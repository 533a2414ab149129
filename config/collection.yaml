# The data-collection grid of `tray-transport collect` (the paper's Sec. IV-B, after GOMP-ST):
# time-optimal straight, level tray moves planned with Ruckig, run in both directions.
line:
  start: [0.20, 0.60, 0.20]     # m in `base`, tray level
  goal: [-0.30, 0.60, 0.20]     # m in `base`
  yaw: 0.0                      # rad, tray yaw about z along the whole line
acceleration_limits: [1.0, 1.5, 2.0, 2.5]   # m/s^2 along the line
jerk_limits: [1.0, 4.0, 7.0, 10.0]          # m/s^3 along the line
executions_per_direction: 5     # per setting: this many out and back, without and with each object
object_free_checks_per_direction: 0  # extra object-free executions after calibration (false-alarm checks)
start_delay: 0.5               # s from sending a trajectory to its start (the driver refuses late ones)
settle_time: 0.3                # s after a motion ends before the next is sent
# The objects, one at a time, on the tray (tray frame, m; kg).
objects:
  - {name: cube, material: PLA, mu_s: 0.21, mass: 0.1, centroid: [0.0, 0.0, 0.025]}
  - {name: small_glass, material: glass, mu_s: 0.17, mass: 0.15, centroid: [0.0, 0.0, 0.04]}
