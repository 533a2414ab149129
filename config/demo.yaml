# The paper's evaluation protocol for `tray-transport demo` (Sec. V, Tables I and II), run on
# the simulated workcell. Objects are what the simulator places on the tray (true mu_s);
# the planner gets the mu_s the demo measures by tilting.
start: [0.75, 0.30, 0.20]        # m in `base`, tray level
goal: [0.15, 0.80, 0.20]         # m in `base`, tray level
executions: 5                    # per configuration and method
around_radius: 0.07              # m from the tray centre, for several objects evenly around it
tilt_step: 0.01                  # rad per step of the mu_s measurement
training:                        # model name -> material of the slip events it learns from
  learned_pla: PLA
  learned_glass: glass
materials:                       # the simulator's true static friction on the tray
  PLA: 0.21
  aluminium: 0.18
  glass: 0.17
  cupronickel: 0.21
  polycarbonate: 0.30
# name, material, mass (kg), centroid height above the tray (m), count; and the paper's
# Table I (mean displacement, mm; "Fail": fell off) and Table II (duration, s).
configurations:
  - {name: cube_x1, label: "Cube ×1", material: PLA, mass: 0.10, height: 0.025, count: 1,
     paper_displacement_mm: {coulomb: 18.3, learned_pla: 8.1, learned_glass: 2.7, as_coulomb: 3.9, as_none: Fail},
     paper_duration_s: {coulomb: 1.124, learned_pla: 1.212, learned_glass: 1.406}}
  - {name: gusset_x1, label: "Gusset ×1", material: aluminium, mass: 0.06, height: 0.006, count: 1,
     paper_displacement_mm: {coulomb: 15.9, learned_pla: 6.1, learned_glass: 1.5, as_coulomb: 2.7, as_none: Fail},
     paper_duration_s: {coulomb: 1.160, learned_pla: 1.272, learned_glass: 1.500}}
  - {name: glass_small_x1, label: "Glass small ×1", material: glass, mass: 0.15, height: 0.04, count: 1,
     paper_displacement_mm: {coulomb: 15.3, learned_pla: 2.8, learned_glass: 1.4, as_coulomb: 2.1, as_none: Fail},
     paper_duration_s: {coulomb: 1.174, learned_pla: 1.382, learned_glass: 1.516}}
  - {name: coin_x1, label: "Coin ×1", material: cupronickel, mass: 0.0057, height: 0.0009, count: 1,
     paper_displacement_mm: {coulomb: 14.7, learned_pla: 7.6, learned_glass: 1.9, as_coulomb: 3.2, as_none: 35.2},
     paper_duration_s: {coulomb: 1.124, learned_pla: 1.212, learned_glass: 1.406}}
  - {name: glass_big_x1, label: "Glass big ×1", material: glass, mass: 0.40, height: 0.06, count: 1,
     paper_displacement_mm: {coulomb: 8.2, learned_pla: 2.6, learned_glass: 1.7, as_coulomb: 2.3, as_none: "-"},
     paper_duration_s: {coulomb: 1.174, learned_pla: 1.382, learned_glass: 1.516}}
  - {name: gusset_x3, label: "Gusset ×3", material: aluminium, mass: 0.06, height: 0.006, count: 3,
     paper_displacement_mm: {coulomb: 16.7, learned_pla: 9.0, learned_glass: 4.6, as_coulomb: 4.6, as_none: Fail},
     paper_duration_s: {coulomb: 1.200, learned_pla: 1.282, learned_glass: 1.526}}
  - {name: coin_x4, label: "Coin ×4", material: cupronickel, mass: 0.0057, height: 0.0009, count: 4,
     paper_displacement_mm: {coulomb: 18.3, learned_pla: 12.4, learned_glass: 1.8, as_coulomb: 3.6, as_none: 26.5},
     paper_duration_s: {coulomb: 1.176, learned_pla: 1.316, learned_glass: 1.500}}
  - {name: glass_small_x4, label: "Glass small ×4", material: glass, mass: 0.15, height: 0.04, count: 4,
     paper_displacement_mm: {coulomb: 13.2, learned_pla: 3.1, learned_glass: 1.5, as_coulomb: 2.3, as_none: Fail},
     paper_duration_s: {coulomb: 1.226, learned_pla: 1.406, learned_glass: 1.525}}
  - {name: disc_x1, label: "Disc ×1", material: polycarbonate, mass: 0.016, height: 0.0006, count: 1,
     paper_displacement_mm: {coulomb: 15.1, learned_pla: 5.3, learned_glass: 1.4, as_coulomb: 3.8, as_none: 21.2},
     paper_duration_s: {coulomb: 1.058, learned_pla: 1.396, learned_glass: 1.372}}
# The --quick variant (CI): fewer configurations and executions, the small collection grid.
quick:
  configurations: [cube_x1, glass_small_x4]
  executions: 2
  online_rounds: {rounds: 2, executions: 1}
# After the evaluation: rounds with the loop live (tray_transport.apps.online_rounds). Each
# configuration is planned with the latest learned model of its material (else learned_glass);
# the trainer refreshes a model once refresh_after_events new slip events of its material are logged.
online_rounds:
  rounds: 3                # the budget
  executions: 2            # per configuration and round
  improvement_mm: 0.05     # a round that lowers the mean displacement by less ends the rounds
  refresh_after_events: 5
