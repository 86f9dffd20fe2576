# Figure eight - beyond the paper: a lemniscate in the horizontal plane (1 m along x, 0.5 m along y) at 1 m, 3 s per lap, 2 laps; the minimal mismatch of S1-S4. A trajectory the robust profile was not chosen on (config/sweeps/figure_eight.yaml, docs/profiles.md "Flights it was not chosen on").
# Its peak accelerations: a (2 pi / T)^2 = 4.4 m/s^2 along x, 2 b (2 pi / T)^2 = 8.8 m/s^2 along y.
#
# A ROS 2 params file: `ros2 run hexa_sim sim_node --ros-args --params-file figure8.yaml`
# (and likewise for nmpc_node) starts the scenario by hand; `tdcqp run --scenario figure8`
# starts the whole graph with it.  Keys /**/NODE match the node in any namespace.
# Composed from parts/figure8.yaml and parts/{realism,minimal_mismatch}.yaml by
# `python -m tdcqp_bringup.scenario_parts`: edit the parts, not this file.
#
# The realism of every scenario: what a real vehicle's sensors, ESCs and rotors add to the
# ideal model (sources and the estimates behind them: src/hexa_sim/README.md "Realism"), and
# the NMPC's latency in the running graph (a parameter of the graph: sim_node's lockstep and
# inner_node's loop take the same).
#
# The minimal, unavoidable mismatch of a real robot (paper Sec. V-A: "minimal model
# mismatches are always present ... because of air turbulences and imprecise
# assembly"), the same in every scenario of the paper, from physical reasons:
#   - inertia 15-20 % above the nominal: "the inertia is one of the most uncertain
#     parameters in MAVs, while the mass is easier to measure" (Sec. V-C 1), mass +1 %;
#   - CoM a few mm off the geometric centre (battery placement);
#   - imperfect assembly (Sec. V-C 1: "the internal forces" of the tilted rotors no
#     longer cancel, the cause the paper gives for NMPC's constant yaw offset): every
#     propeller axis turned by the same 1.6 deg about its arm (the motor mounts all
#     twisted the same way) plus a scatter under 1 deg. 1.6 deg was identified
#     once, on S1, from the paper's NMPC-alone yaw RMS of 3.9 deg (our S1 then gives
#     ~4 deg); the other scenarios reuse it unchanged, so their yaw is a prediction;
#   - thrust coefficient 3 % below the datasheet, drag 10 % above (propeller wear,
#     air density), motors 20 % slower than the nominal time constant;
#   - turbulence: air bouncing against the walls of an indoor arena.
/**:
  ros__parameters:
    horizon_latency: 0.003             # s, NMPC latency d (realism): the graph's solve p99 rounded up
/**/sim_node:
  ros__parameters:
    imu.vibration_accel_amplitude: 2.0     # m/s^2 at w_max, rotor imbalance at 1/rev
    imu.vibration_gyro_amplitude: 0.05     # rad/s at w_max
    imu.accel_bias: [0.05, -0.04, 0.08]    # m/s^2, turn-on bias (then the random walk)
    imu.gyro_bias: [0.003, -0.002, 0.004]  # rad/s
    esc.max_acceleration: 4000.0           # rad/s^2, motor torque / rotor inertia
    esc.command_delay: 0.002               # s, command transport to the motors
    esc.battery_sag_per_minute: 0.01       # fraction of w_max per minute of flight
    aero.rotor_drag_coefficient: 3.0e-4    # N s/(m rad/s), per rotor
    mismatch.mass_scale: 1.01
    mismatch.inertia_scale: [1.15, 1.15, 1.20]
    mismatch.com_offset: [0.004, -0.003, 0.010]
    mismatch.tilt_deg: [2.4, 1.0, 2.1, 0.7, 2.3, 1.2]   # 1.6 + [0.8, -0.6, 0.5, -0.9, 0.7, -0.4]
    mismatch.thrust_coefficient_scale: 0.97
    mismatch.drag_coefficient_scale: 1.10
    mismatch.time_constant_scale: 1.20
    wind.turbulence_std: 0.3
    wind.turbulence_time_constant: 0.5
    wind.torque_std: 0.02
/**/nmpc_node:
  ros__parameters:
    trajectory.type: figure_eight
    trajectory.radius_x: 1.0           # a, m
    trajectory.radius_y: 1.0           # b, m (y = b/2 sin 2 th)
    trajectory.period: 3.0             # T, s per lap
    trajectory.laps: 2.0
    trajectory.ramp_duration: 2.0      # s, speed ramped up and down
    trajectory.height: 1.0             # m
