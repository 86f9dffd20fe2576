# tdcqp sweep calibration: how much of the result rests on the constants fitted to the paper?
#
#   tdcqp sweep calibration --out out/sweep_calibration
#
# plant:
#   calibrated        the project's vehicle (c_f = 2.0e-3 N/Hz^2, 3.4x the literature figure,
#                     chosen so that Table I's Gbar approximates c_f M^-1 in Hz^2; spin-down
#                     slower than spin-up, 0.042 vs 0.025 s: plausible, not measured)
#   literature_cf     c_f = 5.9e-4 N/Hz^2 (the LAAS Tilt-Hex figure), speed limits scaled to the
#                     same thrust range, mass-breakdown inertia; plant and nominal model alike
#                     (config/vehicles/tilthex_literature_cf.yaml)
#   symmetric_spin_down  the simulator's motors spin down as fast as they spin up (0.025 s)
# twist: the mean motor-mount twist (every propeller axis turned the same way about its arm),
#   the constant fitted to the paper's NMPC-alone yaw RMS (1.6 deg), 0-2 deg; the per-rotor
#   scatter [0.8, -0.6, 0.5, -0.9, 0.7, -0.4] deg of the scenarios kept.
# The chirp of S2's f_m = 0.52 Hz (saturating), short flights as in default.yaml.
name: calibration
base: S1
controllers: [none, tdc, tdcqp]
samples: 1
seed: 0
set:
  nmpc_node.trajectory.takeoff_duration: 2.0
  nmpc_node.trajectory.takeoff_hold: 1.0
  nmpc_node.trajectory.landing_hold: 0.0
  nmpc_node.trajectory.landing_duration: 0.0
  nmpc_node.trajectory.duration: 10.0
  nmpc_node.trajectory.peak_frequency: 0.52
axes:
  plant:
    levels:
      calibrated: {}
      literature_cf:
        sim_node.vehicle_file: "{spec_dir}/../vehicles/tilthex_literature_cf.yaml"
        nmpc_node.vehicle_file: "{spec_dir}/../vehicles/tilthex_literature_cf.yaml"
        inner_node.vehicle_file: "{spec_dir}/../vehicles/tilthex_literature_cf.yaml"
      symmetric_spin_down:
        sim_node.vehicle_file: "{spec_dir}/../vehicles/tilthex_symmetric_spin_down.yaml"
  twist:
    levels:
      "0.0": {sim_node.mismatch.tilt_deg: [0.8, -0.6, 0.5, -0.9, 0.7, -0.4]}
      "1.0": {sim_node.mismatch.tilt_deg: [1.8, 0.4, 1.5, 0.1, 1.7, 0.6]}
      "1.6": {sim_node.mismatch.tilt_deg: [2.4, 1.0, 2.1, 0.7, 2.3, 1.2]}
      "2.0": {sim_node.mismatch.tilt_deg: [2.8, 1.4, 2.5, 1.1, 2.7, 1.6]}
map: [twist, plant]
