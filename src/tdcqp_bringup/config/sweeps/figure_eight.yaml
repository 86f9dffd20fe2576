# tdcqp sweep figure_eight: the robust profile on flights it was not chosen on. Not the chirp (a
# figure eight, scenarios/figure8.yaml) and other mismatches than the robustness spec's:
#
#   tdcqp sweep figure_eight --out out/sweep_figure_eight     (docs/profiles.md "Flights it was not chosen on")
#
#   minimal    the scenario's minimal mismatch (S1-S4's);
#   mass30     + 30 % mass (no payload: a heavier battery);
#   offaxis    + one 350 g pendulum payload on a 0.3 m rope, hung 0.2 m off the centre along y_R;
#   rotor4_30  rotor 4 (on -x_R) 30 % weaker in thrust and drag from take-off on.
# Lap period 3.5 / 3.0 / 2.6 s (peak accelerations 3.2 / 4.4 / 5.8 m/s^2 along x, twice that along y),
# 2 laps after a 2 s take-off and 1 s hold, no landing; 3 seeds; NMPC alone, TDC-QP with the paper's
# law, TDC-QP with the robust profile: 3 x 4 cells x 3 seeds x 3 controllers = 108 flights.
name: figure_eight
base: figure8
controllers: [none, tdcqp, "tdcqp:robust"]
samples: 3
seed: 0
set:
  nmpc_node.trajectory.takeoff_duration: 2.0
  nmpc_node.trajectory.takeoff_hold: 1.0
  nmpc_node.trajectory.landing_hold: 0.0
  nmpc_node.trajectory.landing_duration: 0.0
axes:
  period:
    param: nmpc_node.trajectory.period
    values: [3.5, 3.0, 2.6]
  mismatch:
    levels:
      minimal: {}
      mass30:
        sim_node.mismatch.mass_scale: 1.3
      offaxis:
        sim_node.payload.count: 1
        sim_node.payload.mass: [0.35]
        sim_node.payload.rope_length: [0.3]
        sim_node.payload.anchor_x: [0.0]
        sim_node.payload.anchor_y: [0.2]
        sim_node.payload.anchor_z: [-0.03]
        sim_node.payload.radius: [0.03]
      rotor4_30:
        sim_node.mismatch.thrust_coefficient_scale: [0.97, 0.97, 0.97, 0.679, 0.97, 0.97]
        sim_node.mismatch.drag_coefficient_scale: [1.10, 1.10, 1.10, 0.77, 1.10, 1.10]
map: [period, mismatch]
