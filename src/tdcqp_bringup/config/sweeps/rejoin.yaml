# tdcqp sweep rejoin: the NMPC lost for 1.5 s at the chirp's fast part of S1, with and without
# the NMPC's rejoin (tdcqp_nmpc/rejoin.py; docs/faults-and-failsafes.md "The rejoin"):
#
#   tdcqp sweep rejoin --out out/sweep_rejoin
#
# Each stall is the fault `nmpc_stall@T:1.5` written as the parameters `tdcqp run --fault` sets:
# the NMPC silent in [T, T + 1.5) and the lockstep gates told not to wait for horizons there.
# Without the rejoin the failsafe holds the vehicle at its stop point to the end (the returning
# NMPC plans 40-80 deg to catch the chirp up, the hand-back gate waits for <= 30 deg); with it the
# vehicle is handed back and tracks again.  e_p over the tracking phase to 25 s says which.
name: rejoin
base: S1
controllers: [tdcqp]
duration: 25.0
samples: 1
seed: 0
axes:
  stall_at:
    levels:
      "14.0": {nmpc_node.fault.stall: [14.0, 15.5], sim_node.lockstep.horizon_gaps: [14.0, 15.5],
               inner_node.lockstep.horizon_gaps: [14.0, 15.5]}
      "15.0": {nmpc_node.fault.stall: [15.0, 16.5], sim_node.lockstep.horizon_gaps: [15.0, 16.5],
               inner_node.lockstep.horizon_gaps: [15.0, 16.5]}
      "15.9": {nmpc_node.fault.stall: [15.9, 17.4], sim_node.lockstep.horizon_gaps: [15.9, 17.4],
               inner_node.lockstep.horizon_gaps: [15.9, 17.4]}
      "17.0": {nmpc_node.fault.stall: [17.0, 18.5], sim_node.lockstep.horizon_gaps: [17.0, 18.5],
               inner_node.lockstep.horizon_gaps: [17.0, 18.5]}
      "18.0": {nmpc_node.fault.stall: [18.0, 19.5], sim_node.lockstep.horizon_gaps: [18.0, 19.5],
               inner_node.lockstep.horizon_gaps: [18.0, 19.5]}
  rejoin:
    levels:
      "on": {}
      "off": {nmpc_node.rejoin.distance: 0.0}
map: [stall_at, rejoin]
