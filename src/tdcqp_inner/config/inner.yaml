# Parameters of inner_node (tdcqp_inner): the 1 kHz inner loop of the paper, Sec. IV.
# Flat names, scalar or homogeneous-list values (ROS 2 rules).  The only place that
# holds defaults: every parameter of inner_node is here but those it shares with other
# nodes (profile, vehicle_file, horizon_latency, nmpc_period, frames, ...: tdcqp_core's
# config/graph.yaml, tdcqp_core.param_spec.GRAPH); what each one means, its unit,
# range and whether `ros2 param set` may change it in flight is tdcqp_inner.params.SPEC
# (`ros2 param describe /inner_node k_p` shows it).  Inputs u are squared rotor speeds in
# Hz^2 (tdcqp_core.units), the unit in which Table I holds.
inner_node:
  ros__parameters:
    # --- loop ------------------------------------------------------------------
    inner_mode: tdcqp              # none | tdc (11) | tdcqp (14)-(18) | indi (13)
    rate: 1000.0                   # Hz, tick rate; the filters are designed for it
    odometry_rate: 100.0           # Hz, estimator odometry for the NMPC (on ticks that are multiples of its period)
    horizon_timeout: 0.05          # s: no new horizon by node 1's time + this -> follow the last one along
                                   # its later nodes (said, counted); then the failsafe (failsafe_*)
    mocap_timeout: 0.05            # s without a mocap sample fused -> estimate on the IMU alone (said, counted)
    idle_before_first_horizon: true  # rotors at u_min until the first horizon (safe on the ground)
    # --- failsafe: the NMPC lost -> brake to a stop, then hover there (tdcqp_inner/failsafe.py) ---
    failsafe_follow_time: 1.0      # s, [0, 10]: a late horizon is followed this long past node 1 + horizon_timeout,
                                   # at most to its last node (1 s: the whole horizon), then the braking starts
    failsafe_tilt_max: 20.0        # deg, (0, 60]: tilt limit of the braking reference
    failsafe_accel_z: 1.0          # m/s^2, (0, 5]: vertical deceleration limit
    failsafe_jerk: 30.0            # m/s^3, (0, 1000]: peak jerk per axis
    failsafe_yaw_accel: 2.0        # rad/s^2, (0, 100]: the yaw rate brought to zero, then the yaw held
    failsafe_attitude_blend: 0.3   # s, [0, 5]: from the estimated attitude to the braking one
    failsafe_handback_time: 0.0    # s, [0, 5]: blend from the braking reference to a returning horizon (0: at once)
    failsafe_handback_tilt: 30.0   # deg, (0, 90]: a returning horizon that plans more tilt is not taken yet
    failsafe_handback_wait: 0.5    # s, [0, 100]: the returning horizons stay within it this long, then the hand-back
    failsafe_probation_time: 2.0   # s, [0, 100]: after a hand-back, a horizon tilting more than that brakes again
    failsafe_max_error: 0.5        # m, (0, 100]: position error from the braking reference that fails it (re-planned)
    failsafe_saturation_time: 0.3  # s, (0, 10]: QP at a bound that long while braking counts as a failure
    # --- Table I (TDC-QP column) -------------------------------------------------
    gbar_fxy: [0.003, 0.003]       # Gbar = diag(gbar_fxy, gbar_fz, gbar_tau) of (7)
    gbar_fz: 0.0006
    gbar_tau: [0.03, 0.03, 0.03]
    tdc_gbar_tau: [0.015, 0.015, 0.015]   # mode tdc only (paper Sec. V-C)
    k_p: [9.0, 9.0, 9.0]           # PD action (12)
    k_q: [9.0, 9.0, 9.0]
    k_v: [4.242, 4.242, 4.242]
    k_omega: [4.242, 4.242, 4.242]
    q2: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]    # Q_2 of (14a)
    u2: [1.0e-8, 1.0e-8, 1.0e-8, 1.0e-8, 1.0e-8, 1.0e-8]   # U_2 of (14a), one per rotor
    lpf_cutoff: 5.0                # Hz, f: 2nd-order Butterworth on every feedback signal
    actuator_time_constant: 0.02   # s, tau_1: A(z), estimate of u0
    # --- beyond the paper (profile robust sets some; docs/profiles.md) -----------
    u0_model: lag                  # lag: A(z) with tau_1 (the paper) | actuator: the nominal vehicle's rotors
    qp_slew_box: false             # tdcqp: box (17) within what the ESC slew lets act (the nominal vehicle's)
    gbar_adapt: false              # Gbar scaled by an online estimate of the plant's effectiveness / the nominal
    gbar_adapt_time: 2.0           # s, (0, 1000]: its forgetting time (slow against the loop)
    gbar_adapt_window: 0.05        # s, (0, 1]: the changes are taken over this window
    gbar_adapt_bounds: [0.5, 1.5]  # [lo, hi] of the estimate over the nominal effectiveness
    gbar_adapt_excitation: 1.0     # m/s^2 | rad/s^2: excitation before an axis's estimate is used
    rotor_adapt: false             # each rotor's column of G scaled by an estimate of its effectiveness
    rotor_adapt_time: 1.0          # s, (0, 1000]: its forgetting time
    rotor_adapt_bounds: [0.5, 1.2] # [lo, hi] of a rotor's effectiveness over the median rotor's
    rotor_adapt_ridge: 0.1         # ridge toward 1, over the mean diagonal of the estimate's information
    # --- input bounds (17) --------------------------------------------------------
    use_vehicle_u_bounds: true     # the nominal vehicle's speed_min^2 / speed_max^2 (as the NMPC)
    u_min: 400.0                   # Hz^2, only if use_vehicle_u_bounds is false (inside the vehicle's)
    u_max: 11025.0                 # Hz^2, idem
    # --- QP: ProxQP dense, box constraints; see src/tdcqp_inner/README.md ----------
    qp_eps_abs: 1.0e-4             # on the scaled problem (du = s z, s = (u_max - u_min)/2); polish makes it exact (measured: docs/benchmarks.md "Design notes")
    qp_eps_rel: 0.0
    qp_max_iter: 50
    qp_initial_guess: cold         # cold | warm (warm start drifts over a flight: measured)
    qp_reset_proximal: true        # rho, mu_in back to their defaults every tick
    qp_check_duality_gap: false
    qp_polish: true                # exact active-set KKT check / refinement of the answer
    qp_polish_max_iter: 12
    qp_skip_unconstrained: true    # no bound active at the unconstrained minimiser: it is the answer
    qp_warm_active_set: true       # a bound active on the last tick: try its active set first (exact KKT check)
    # --- estimator (match the sensors; defaults = hexa_sim's sensor noise) --------
    estimator_accel_noise: 0.05    # m/s^2, accelerometer white noise per sample
    estimator_gyro_noise: 0.003    # rad/s, gyro white noise per sample
    estimator_gyro_bias_walk: 1.0e-4   # rad/s/sqrt(s)
    estimator_accel_walk: 0.5      # m/s^2/sqrt(s), unmodelled acceleration (tuning)
    estimator_position_noise: 0.0005   # m, mocap position noise per axis
    estimator_attitude_noise: 0.002    # rad, mocap attitude noise per axis
    estimator_history: 0.1         # s, late mocap samples up to this age are fused
    # --- node: fusion timing, input guards, frames, fault injection -----------------
    mocap_fusion_delay: 0.007      # s; a mocap sample stamped t is first used at the first tick >= t + this
    lockstep: true                 # sim_node runs in lockstep: the tick after an NMPC tick waits for its horizon
    lockstep.horizon_timeout: 2.0  # s wall a tick waits for that horizon at most (logged, counted)
    horizon_max_lead: 0.01         # s; a horizon stamped further ahead of the last IMU tick is rejected
    horizon_max_age: 0.5           # s; a horizon stamped further behind the last IMU tick is rejected
    horizon_max_offset: 1.0        # m; a horizon whose node 0 is further from the estimate is rejected
    mocap_max_lead: 0.05           # s; a mocap sample stamped further ahead of the last IMU tick is rejected
    imu_max_jump: 0.1              # s; a later IMU sample is rejected until 10 consistent ones confirm the jump
    publish_status: true           # inner/status at status_rate
    status_rate: 100.0             # Hz; 1000 = every tick (docs/time-and-lockstep.md "Rates": 1 kHz cost ... CPU-s per sim-s)
    diagnostics.period: 1.0        # s wall between /diagnostics reports
    metrics.window: []             # [start, end] s: saturated ticks counted here (tdcqp run: the tracking interval)
    fault.cmd_nan: []              # [start, end, ...] s: publish NaN commands (fault injection)
    fault.qp_fail: []              # [start, end, ...] s: the QP reports failure (fault injection)
