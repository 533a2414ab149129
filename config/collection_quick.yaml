# A small grid for CI and `--quick` runs, chosen so that the PLA cube and the small glass both
# slide over a spread of speeds (about 0.20-0.34 m/s and 0.13-0.44 m/s).
line:
  start: [0.20, 0.60, 0.20]     # m in `base`, tray level
  goal: [-0.30, 0.60, 0.20]     # m in `base`
  yaw: 0.0                      # rad
acceleration_limits: [1.5, 2.5]   # m/s^2 along the line
jerk_limits: [5.5, 10.0]          # m/s^3 along the line
executions_per_direction: 3
object_free_checks_per_direction: 0
start_delay: 0.5               # s from sending a trajectory to its start (the driver refuses late ones)
settle_time: 0.3                # s
objects:
  - {name: cube, material: PLA, mu_s: 0.21, mass: 0.1, centroid: [0.0, 0.0, 0.025]}
  - {name: small_glass, material: glass, mu_s: 0.17, mass: 0.15, centroid: [0.0, 0.0, 0.04]}
# Two planner arcs (see config/collection.yaml): slips of the glass at ~1.0 and ~1.5 m/s.
arcs:
  start: [0.75, 0.30, 0.20]
  goal: [0.15, 0.80, 0.20]
  levels: [0.75, 0.45]
  reference_object: glass_coupon
  executions_per_direction: 1
  calibrations_per_direction: 3
  objects:                        # flat coupons at the tray centre: the tray origin's demand is theirs
    - {name: pla_coupon, material: PLA, mu_s: 0.21, mass: 0.02, centroid: [0.0, 0.0, 0.001]}
    - {name: glass_coupon, material: glass, mu_s: 0.17, mass: 0.03, centroid: [0.0, 0.0, 0.001]}
