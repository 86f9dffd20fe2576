# Scenario 2 - aggressive trajectory (paper Sec. V-C 2): chirp f_m = 0.52 Hz, t_bar = 26.9 s; only the minimal mismatch; the lateral acceleration A (2 pi f_m)^2 = 10.7 m/s^2 drives the rotors into saturation.
# parts: realism minimal_mismatch chirp
/**/nmpc_node:
  ros__parameters:
    trajectory.peak_frequency: 0.52    # f_m, Hz (instantaneous frequency at t_bar/2)
    trajectory.duration: 26.9          # t_bar, s
