# Scenario 1 - nominal conditions (paper Sec. V-C 1): chirp f_m = 0.40 Hz, t_bar = 20 s; only the minimal mismatch, no saturation expected.
# parts: realism minimal_mismatch chirp
