# tdcqp sweep default: how does each inner loop's crash rate, and its tracking error against
# NMPC alone, grow with saturation and with model mismatch?
#
#   tdcqp sweep default --out out/sweep        (docs/sweeps.md)
#
# Saturation: the chirp's peak frequency f_m (S1 is 0.40 Hz, no saturation by design; S2 is
# 0.52 Hz and saturates; 0.60 Hz asks A (2 pi f_m)^2 = 14.2 m/s^2 of lateral acceleration).
# Mismatch: S1's minimal mismatch; + S4's two pendulum payloads (300 g below the CoM, 220 g
# on motor 1's arm: 17 % more mass, off-centre); + payloads and a plant heavier to turn
# (inertia x1.3 on top of the minimal x1.15-1.20) with 8 % less thrust per rotor (worn
# propellers / thin air) -- none of it known to the controllers.
# Short flights: take-off 2 s + 1 s hold, then a 10 s chirp (its frequency peaks at f_m at
# 5 s), no landing: 13 s of sim time per flight, the chirp's aggressive middle kept.
# Each cell x controller has `samples` flights with different seeds (sensor noise,
# turbulence, IMU biases): 3 x 3 x 3 controllers x 2 seeds = 54 flights.
name: default
base: S1
controllers: [none, tdc, tdcqp]
samples: 2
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
map: [f_m, mismatch]
