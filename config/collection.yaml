# The data-collection grid of `tray-transport collect` (the paper's Sec. IV-B, after GOMP-ST):
# time-optimal straight, level tray moves planned with Ruckig, run in both directions, and the
# planner's own transports at constant friction levels (arcs) for the speeds transports reach.
# Lines: constant-acceleration plateaus at 0.91-0.97 of mu_s g of the glass (0.17) and the PLA cube
# (0.21), reached by a 20 m/s^3 ramp: an object breaks loose on the plateau where the vibration has
# brought alpha_true below the plateau's ratio (0.15-0.47 m/s), where the demand is constant, so the
# detector's timing error costs nothing (on a ramp the demand sweeps at j / (mu_s g), 3-12 /s).
line:
  start: [0.20, 0.60, 0.20]     # m in `base`, tray level
  goal: [-0.30, 0.60, 0.20]     # m in `base`
  yaw: 0.0                      # rad, tray yaw about z along the whole line
acceleration_limits: [1.5, 1.57, 1.62, 1.93, 2.0]   # m/s^2 along the line
jerk_limits: [20.0]                                 # m/s^3 along the line
executions_per_direction: 3     # per setting: this many out and back, without and with each object
object_free_checks_per_direction: 0  # extra object-free executions after calibration (false-alarm checks)
start_delay: 0.5               # s from sending a trajectory to its start (the driver refuses late ones)
settle_time: 0.3                # s after a motion ends before the next is sent
# The objects, one at a time, on the tray (tray frame, m; kg).
objects:
  - {name: cube, material: PLA, mu_s: 0.21, mass: 0.1, centroid: [0.0, 0.0, 0.025]}
  - {name: small_glass, material: glass, mu_s: 0.17, mass: 0.15, centroid: [0.0, 0.0, 0.04]}
# Arcs: the planner's time-optimal transport between the demo's start and goal (m in `base`, tray
# level) for the reference object with alpha = level at every speed, planned once per level and
# direction. The tray reaches ~1.6 m/s on each; the glass slides where alpha_true(v) falls below the
# level (0.95: ~0.45 m/s, 0.75: ~0.95, 0.55: ~1.3, 0.45: ~1.45), the PLA (mu_s 0.21) later. The arcs
# carry flat coupons: the tray rotates on an arc, and the detector reports the tray origin's motion,
# which is the demand on a coupon at the centre but not on an object 4 cm above it.
arcs:
  start: [0.75, 0.30, 0.20]
  goal: [0.15, 0.80, 0.20]
  levels: [0.95, 0.85, 0.75, 0.65, 0.55, 0.45, 0.35]
  reference_object: glass_coupon
  executions_per_direction: 3     # per level and object
  calibrations_per_direction: 3   # object-free, first: the detector's references of each arc
  objects:                        # flat coupons at the tray centre: the tray origin's demand is theirs
    - {name: pla_coupon, material: PLA, mu_s: 0.21, mass: 0.02, centroid: [0.0, 0.0, 0.001]}
    - {name: glass_coupon, material: glass, mu_s: 0.17, mass: 0.03, centroid: [0.0, 0.0, 0.001]}
