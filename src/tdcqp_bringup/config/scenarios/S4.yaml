# Scenario 4 - heavy mismatch and saturation (paper Sec. V-C 4): the chirp of scenario 1 with two pendulum masses unknown to the controllers: 300 g slightly below the CoM and 220 g on the arm of motor 1 (on +x_R), which pull and twist the frame.
#
# A ROS 2 params file: `ros2 run hexa_sim sim_node --ros-args --params-file S4.yaml`
# (and likewise for nmpc_node) starts the scenario by hand; `tdcqp run --scenario S4`
# starts the whole graph with it.  Keys /**/NODE match the node in any namespace.
# Composed from parts/S4.yaml and parts/{realism,minimal_mismatch,chirp}.yaml by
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
#
# The paper's chirp (19) along y: A = 1 m at z_bar = 1 m; scenario 1's f_m = 0.40 Hz over
# t_bar = 20 s (S2 sets its own f_m and t_bar).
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
    # 300 g slightly below the CoM, 220 g on the arm of motor 1 (paper Fig. 5(a))
    payload.count: 2
    payload.mass: [0.300, 0.220]
    payload.rope_length: [0.25, 0.20]
    payload.anchor_x: [0.0, 0.20]
    payload.anchor_y: [0.0, 0.0]
    payload.anchor_z: [-0.06, -0.02]
    payload.radius: [0.03, 0.03]         # m, the masses as spheres (ground contact)
/**/nmpc_node:
  ros__parameters:
    trajectory.type: chirp
    trajectory.axis: "y"                # quoted: a bare y is a YAML 1.1 boolean
    trajectory.amplitude: 1.0          # A, m
    trajectory.peak_frequency: 0.40    # f_m, Hz (instantaneous frequency at t_bar/2)
    trajectory.duration: 20.0          # t_bar, s
    trajectory.height: 1.0             # z_bar, m
