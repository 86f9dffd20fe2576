# Hover: take off to 1 m, hover, land; the true vehicle equals the nominal one
# (no mismatch, no wind), sensors with their default noise.  The smoke test of
# the closed loop: every inner mode must hold position within a few cm here.
# parts: realism
/**/nmpc_node:
  ros__parameters:
    trajectory.type: hover
    trajectory.duration: 5.0           # s of hover after take-off
    trajectory.height: 1.0             # m
