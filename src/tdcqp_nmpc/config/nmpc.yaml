# NMPC outer loop (paper Sec. III, Table I).  ROS 2 params file; flat names.
# Weights hold with the input u = w^2 in Hz^2 (see tdcqp_core/units.py and
# src/tdcqp_nmpc/README.md); positions m, attitude error (4) dimensionless,
# velocities m/s, rates rad/s.  Q_N = weights.terminal_scale * Q (paper: Q_N = Q).
# The only place that holds defaults: every parameter of nmpc_node is here but those it shares
# with other nodes (profile, vehicle_file, nmpc_period, frame_id.world, ...: tdcqp_core's
# config/graph.yaml); meaning, unit, range and live / read-only: tdcqp_nmpc.params.SPEC
# (`ros2 param describe`).
nmpc_node:
  ros__parameters:
    # --- OCP (3a)-(3d) --------------------------------------------------------
    weights.position: [250.0, 250.0, 250.0]        # Q_p
    weights.attitude: [10.0, 10.0, 10.0]           # Q_q, on the error vector of (4)
    weights.velocity: [5.0, 5.0, 5.0]              # Q_v
    weights.angular_velocity: [0.1, 0.1, 0.1]      # Q_omega
    weights.input: [1.0e-8, 1.0e-8, 1.0e-8, 1.0e-8, 1.0e-8, 1.0e-8]  # U, on u - u_hover [1/Hz^4]
    weights.terminal_scale: 1.0                    # Q_N = scale * Q
    horizon.nodes: 20                              # N
    horizon.dt: 0.05                               # s, RK4 step and node spacing (1 s horizon)
    # --- solver ---------------------------------------------------------------
    solver.mode: rti                               # rti (one Gauss-Newton SQP step) | converged
    solver.qp_solver: hpipm                        # RTI QP solver: hpipm | qrqp | osqp
    solver.hpipm_mode: speed                       # speed_abs | speed | balance | robust (speed_abs: ~0.1 ms
                                                   # faster, not kept: docs/benchmarks.md "Design notes")
    solver.qp_max_iter: 50                         # QP interior-point iterations
    solver.qp_tol: 1.0e-6                          # QP residual tolerance (speed_abs: of complementarity only)
    solver.initial_iterations: 5                   # SQP steps on the first call / after a reset
    solver.converged_solver: ipopt                 # converged mode NLP solver: ipopt | fatrop
    solver.converged_max_iter: 200
    solver.converged_tol: 1.0e-8
    solver.max_failures: 5                         # consecutive failures before the warm start is reset to hover
    # --- rejoin: back after a gap, far from the reference (the inner loop's failsafe), a reference back onto it
    rejoin.gap: 0.1                                # s; only after no solve for longer than this (or during a rejoin)
    rejoin.window: 3.0                             # s; ... and within this time of the first solve after it
    rejoin.distance: 0.5                           # m; the estimate further than this from the reference starts one (0: no rejoin at all)
    rejoin.speed: 1.0                              # m/s; so does its velocity further than this from the reference's
    rejoin.accel: 1.5                              # m/s^2, bound of the acceleration it adds to the trajectory's
    rejoin.time_min: 2.0                           # s, shortest rejoin
    rejoin.time_max: 10.0                          # s, longest
    rejoin.tilt: 30.0                              # deg; after a gap <= the horizon, so does a plan tilting more (inner's failsafe_handback_tilt)
    # --- generated code -------------------------------------------------------
    codegen.enabled: true                          # compile the QP-data function to C (else casadi's VM)
    codegen.cache_dir: ""                          # "" = $TDCQP_CACHE_DIR or ~/.cache/tdcqp/nmpc
    codegen.compiler: gcc
    codegen.flags: ["-O2"]
    # --- beyond the paper (docs/profiles.md) ----------------------------------
    reach.input_share: 1.0                         # (0, 1]: the plan's input bounds, the range about hover x this (1: the vehicle's)
    reach.rotor_effectiveness: false               # plan with the inner loop's estimate of each rotor's effectiveness
    # --- node -----------------------------------------------------------------
    trigger: odometry                              # odometry (lockstep) | timer (100 Hz on sim time, realtime)
    max_odometry_age: 0.05                         # s; an older estimate is not solved from (timer trigger)
    odometry_max_lead: 0.1                         # s; an estimate stamped further ahead of /clock is rejected
    bound.odometry: inner_node                     # odometry from this node only ('' = any publisher)
    horizon.nodes_sent: 0                          # nodes 0..K-1 of the horizon published (0: all N + 1; docs/two-machines.md "A thin link")
    horizon.writer_depth: 0                        # KEEP_LAST depth of the mpc/horizon writer (0: node_util.WRITER_DEPTH)
    fault.stall: []                                # [start, end, ...] s: no solve, no horizon (fault injection)
    fault.kill_at: -1.0                            # s: the process kills itself at this sim time (< 0: off)
    fault.horizon_nan: []                          # [start, end, ...] s: publish horizons with NaN states
    fault.horizon_bad_size: []                     # [start, end, ...] s: publish horizons one state short
    # --- reference: a scenario file sets the motion (tdcqp_core/trajectories.py says what
    # each name means; the names of the other motion types are ignored) ----------------
    trajectory.type: hover                         # hover | step | chirp | figure_eight
    trajectory.height: 1.0                         # m, z_bar
    trajectory.origin: [0.0, 0.0]                  # m, x, y of the motion's centre
    trajectory.takeoff_duration: 5.0               # s
    trajectory.takeoff_hold: 2.0                   # s
    trajectory.landing_hold: 1.0                   # s
    trajectory.landing_duration: 5.0               # s
    trajectory.ground_height: 0.2                  # m, body origin standing on the ground (hexa_sim frame.gear_height)
    trajectory.duration: 20.0                      # s of the tracking phase (hover, step, chirp)
    trajectory.step_time: 1.0                      # s into tracking (step)
    trajectory.step_offset: [0.0, 1.0, 0.0]        # m (step)
    trajectory.amplitude: 1.0                      # m, A (chirp)
    trajectory.peak_frequency: 0.4                 # Hz, f_m (chirp)
    trajectory.axis: "y"                           # x | y | z (chirp); quoted: a bare y is a YAML 1.1 boolean
    trajectory.radius_x: 1.0                       # m (figure_eight)
    trajectory.radius_y: 1.0                       # m (figure_eight)
    trajectory.period: 8.0                         # s per lap (figure_eight)
    trajectory.laps: 2.0                           # (figure_eight)
    trajectory.ramp_duration: 2.0                  # s (figure_eight)
