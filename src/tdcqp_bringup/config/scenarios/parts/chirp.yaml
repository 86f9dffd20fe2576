# The paper's chirp (19) along y: A = 1 m at z_bar = 1 m; scenario 1's f_m = 0.40 Hz over
# t_bar = 20 s (S2 sets its own f_m and t_bar).
/**/nmpc_node:
  ros__parameters:
    trajectory.type: chirp
    trajectory.axis: "y"                # quoted: a bare y is a YAML 1.1 boolean
    trajectory.amplitude: 1.0          # A, m
    trajectory.peak_frequency: 0.40    # f_m, Hz (instantaneous frequency at t_bar/2)
    trajectory.duration: 20.0          # t_bar, s
    trajectory.height: 1.0             # z_bar, m
