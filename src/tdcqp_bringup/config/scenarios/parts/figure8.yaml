# Figure eight - beyond the paper: a lemniscate in the horizontal plane (1 m along x, 0.5 m along y) at 1 m, 3 s per lap, 2 laps; the minimal mismatch of S1-S4. A trajectory the robust profile was not chosen on (config/sweeps/figure_eight.yaml, docs/profiles.md "Flights it was not chosen on").
# parts: realism minimal_mismatch
# Its peak accelerations: a (2 pi / T)^2 = 4.4 m/s^2 along x, 2 b (2 pi / T)^2 = 8.8 m/s^2 along y.
/**/nmpc_node:
  ros__parameters:
    trajectory.type: figure_eight
    trajectory.radius_x: 1.0           # a, m
    trajectory.radius_y: 1.0           # b, m (y = b/2 sin 2 th)
    trajectory.period: 3.0             # T, s per lap
    trajectory.laps: 2.0
    trajectory.ramp_duration: 2.0      # s, speed ramped up and down
    trajectory.height: 1.0             # m
