# tdcqp sweep robustness: where does each inner loop lose the vehicle that NMPC alone keeps, and
# does TDC-QP with the robust profile keep it everywhere NMPC alone does?
#
#   tdcqp sweep robustness --out out/sweep_robustness     (docs/sweeps.md "The robustness sweep")
#
# The grid of the default spec (saturation by the chirp's peak frequency f_m, mismatch levels
# unknown to the controllers) with one more mismatch level and five seeds per cell:
#   minimal  S1's minimal mismatch (scenarios/S1.yaml);
#   payload  + S4's two pendulum payloads (300 g below the CoM, 220 g on motor 1's arm);
#   heavy    + the payloads, inertia x1.3 on the minimal x1.15-1.20 and 8 % less thrust per rotor;
#   rotor30  the minimal mismatch with rotor 1 (on +x_R) 30 % weaker in thrust and drag (a chipped
#            propeller from take-off on: per-rotor thrust_coefficient_scale / drag_coefficient_scale,
#            the minimal 0.97 / 1.10 times 0.7 on rotor 1).
# Controllers: NMPC alone, NMPC+TDC (11), NMPC+TDC-QP (14)-(18) with the paper's law, NMPC+TDC-QP
# with the robust profile (tdcqp:robust: inner_node and nmpc_node `profile: robust`), NMPC+INDI (13).
# Short flights as in the default spec: take-off 2 s + 1 s hold, a 10 s chirp peaking at f_m at 5 s,
# no landing (13 s of sim time).  4 x 3 cells x 5 seeds x 5 controllers = 300 flights.
name: robustness
base: S1
controllers: [none, tdc, tdcqp, "tdcqp:robust", indi]
samples: 5
seed: 0
set:
  nmpc_node.trajectory.takeoff_duration: 2.0
  nmpc_node.trajectory.takeoff_hold: 1.0
  nmpc_node.trajectory.landing_hold: 0.0
  nmpc_node.trajectory.landing_duration: 0.0
  nmpc_node.trajectory.duration: 10.0
axes:
  f_m:
    param: nmpc_node.trajectory.peak_frequency
    values: [0.40, 0.52, 0.60]
  mismatch:
    levels:
      minimal: {}
      payload:
        sim_node.payload.count: 2
        sim_node.payload.mass: [0.300, 0.220]
        sim_node.payload.rope_length: [0.25, 0.20]
        sim_node.payload.anchor_x: [0.0, 0.20]
        sim_node.payload.anchor_y: [0.0, 0.0]
        sim_node.payload.anchor_z: [-0.06, -0.02]
        sim_node.payload.radius: [0.03, 0.03]
      heavy:
        sim_node.payload.count: 2
        sim_node.payload.mass: [0.300, 0.220]
        sim_node.payload.rope_length: [0.25, 0.20]
        sim_node.payload.anchor_x: [0.0, 0.20]
        sim_node.payload.anchor_y: [0.0, 0.0]
        sim_node.payload.anchor_z: [-0.06, -0.02]
        sim_node.payload.radius: [0.03, 0.03]
        sim_node.mismatch.inertia_scale: [1.50, 1.50, 1.56]     # 1.3 x the minimal [1.15, 1.15, 1.20]
        sim_node.mismatch.thrust_coefficient_scale: 0.89       # 0.92 x the minimal 0.97
      rotor30:
        sim_node.mismatch.thrust_coefficient_scale: [0.679, 0.97, 0.97, 0.97, 0.97, 0.97]   # 0.7 x 0.97 on rotor 1
        sim_node.mismatch.drag_coefficient_scale: [0.77, 1.10, 1.10, 1.10, 1.10, 1.10]      # 0.7 x 1.10 on rotor 1
map: [f_m, mismatch]
