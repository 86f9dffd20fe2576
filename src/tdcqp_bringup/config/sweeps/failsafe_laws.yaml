# tdcqp sweep failsafe_laws: TDC and INDI (no input constraints) losing the NMPC for 1.5 s at
# the chirp's fast part of S1 (docs/faults-and-failsafes.md "The NMPC lost at speed": without the rejoin, 6 of 10 and
# 3 of 10 flights surviving, kills and 1.5 s stalls together):
#
#   tdcqp sweep failsafe_laws --out out/sweep_failsafe_laws
#
# Stalls as in rejoin.yaml (the parameters `tdcqp run --fault nmpc_stall@T:1.5` sets).
name: failsafe_laws
base: S1
controllers: [tdc, indi]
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
map: [stall_at, rejoin]
