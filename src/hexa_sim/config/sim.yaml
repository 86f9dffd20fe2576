# HexaSim parameters (ROS 2 params file).  Flat dotted names, scalar or homogeneous-list
# values.  The only place that holds defaults: every parameter of sim_node is here but those
# it shares with other nodes (vehicle_file, nmpc_period, horizon_latency, frames, ...:
# tdcqp_core's config/graph.yaml).  Every
# value is validated by hexa_sim.params.SPEC (ranges there; `ros2 param describe`); a
# scenario file overrides only what it changes.  All are read-only while the node runs.  SI units; rotor speeds in rad/s.
# The vehicle itself is tdcqp_core/config/tilthex.yaml; `mismatch.*` turns that nominal
# vehicle into the simulated (true) one via Vehicle.perturbed.
sim_node:
  ros__parameters:
    seed: 0
    noise_enabled: true               # false: every sensor exact, no turbulence

    physics.dt: 0.001                 # s, one tick = one mj_step
    physics.integrator: euler         # euler (semi-implicit) | implicitfast | rk4 (~30 us/step)
    physics.gravity: 0.0              # m/s^2; 0.0 = the vehicle's gravity (9.81)

    imu.rate: 1000.0                  # Hz
    imu.latency: 0.0                  # s; effective latency is max(latency, dt)
    imu.accel_noise_std: 0.05         # m/s^2 per sample (white)
    imu.gyro_noise_std: 0.003         # rad/s per sample (white)
    imu.accel_bias: [0.0, 0.0, 0.0]   # m/s^2, initial
    imu.gyro_bias: [0.0, 0.0, 0.0]    # rad/s, initial
    imu.accel_bias_random_walk: 0.0001   # m/s^2/sqrt(s)
    imu.gyro_bias_random_walk: 0.00001   # rad/s/sqrt(s)
    imu.vibration_accel_amplitude: 0.0   # m/s^2 at max rotor speed (rotor imbalance, 1/rev)
    imu.vibration_gyro_amplitude: 0.0    # rad/s at max rotor speed

    mocap.rate: 200.0                 # Hz
    mocap.latency: 0.005              # s
    mocap.position_noise_std: 0.0005  # m per axis
    mocap.attitude_noise_std: 0.002   # rad per axis (rotation vector)

    rotor_sensor.rate: 100.0          # Hz, ESC telemetry
    rotor_sensor.latency: 0.0         # s
    rotor_sensor.noise_std: 1.0       # rad/s

    ground_truth.rate: 200.0          # Hz, metrics only

    crash.max_tilt_deg: 75.0
    crash.max_touchdown_speed: 1.5    # m/s downward at a ground contact after take-off
    crash.takeoff_clearance: 0.05     # m of the feet above the ground = airborne
    crash.max_distance: 100.0         # m
    crash.max_speed: 30.0             # m/s
    crash.max_angular_rate: 40.0      # rad/s

    start.x: 0.0
    start.y: 0.0
    start.height: 0.0                 # m of the feet above the ground; 0.0 = standing on it
    start.yaw_deg: 0.0
    start.rotors_at_hover: false      # else rotors start at idle (speed_min)

    frame.gear_height: 0.20           # m, body origin above the feet
    frame.gear_radius: 0.22           # m, feet from the centre
    frame.propeller_radius: 0.165     # m, visual only

    wind.velocity: [0.0, 0.0, 0.0]    # m/s, mean (world)
    wind.turbulence_std: 0.0          # m/s per axis
    wind.turbulence_time_constant: 0.5   # s
    wind.drag_coefficient: 0.3        # N s/m, linear air drag on the air-relative velocity
    wind.torque_std: 0.0              # N m per axis, random torque

    # realism (sources in src/hexa_sim/README.md "Realism"): off here, on in the scenarios
    esc.max_acceleration: 0.0         # rad/s^2, |dw/dt| limit of the ESC; 0 = none
    esc.command_delay: 0.0            # s, rotor_speed_cmd -> motor transport delay
    esc.battery_sag_per_minute: 0.0   # fraction of w_max lost per minute of flight
    aero.rotor_drag_coefficient: 0.0  # N s/(m rad/s), per rotor, opposes the in-plane air velocity

    # true vehicle = nominal.perturbed(mismatch); identity values = no mismatch
    mismatch.mass_scale: 1.0
    mismatch.inertia_scale: [1.0, 1.0, 1.0]
    mismatch.com_offset: [0.0, 0.0, 0.0]      # m, added to the CoM
    mismatch.thrust_coefficient_scale: 1.0    # c_f x this: 1 value (every rotor) or one per rotor
    mismatch.drag_coefficient_scale: 1.0      # c_tau x this: 1 value or one per rotor
    mismatch.tilt_deg: [0.0]                  # deg added to every tilt: 1 entry or one per rotor
    mismatch.time_constant_scale: 1.0

    # pendulum payloads: the first payload.count entries of the parallel lists are used
    # (ROS params files cannot hold empty lists, so the lists show the format).
    # Scenario 3: count 1 (350 g near the CoM).  Scenario 4: count 2 with
    # mass [0.30, 0.22], anchor_x [0.0, 0.2], anchor_z [-0.06, -0.02] (motor 1's arm is +x).
    payload.count: 0
    payload.mass: [0.35]                  # kg
    payload.rope_length: [0.25]           # m, anchor to the mass's centre
    payload.anchor_x: [0.0]               # m, body frame
    payload.anchor_y: [0.0]
    payload.anchor_z: [-0.05]
    payload.radius: [0.03]                # m

    # --- the node: clock protocol, start-up, command stamps, frames, fault injection ---
    clock_mode: lockstep              # lockstep | realtime (DESIGN.md Time)
    duration: 0.0                     # s of sim time, then stop (0: run until shut down)
    lockstep.wait_for_horizon: true   # on NMPC ticks also wait for the horizon of that tick
    lockstep.resend_period: 1.0       # s wall without progress -> re-send the current tick
    startup.timeout: 120.0            # s wall, to wait for the controllers before giving up
    startup.min_imu_subscribers: 1    # start once this many nodes listen to imu (inner loop, recorder...)
    startup.settle: 0.5               # s wall the controllers must have been present (discovery completes)
    startup.wait_for_start: false     # also wait for a call of the ~/start service (a recorder is ready)
    clock_rate: 100.0                 # Hz of /clock (docs/time-and-lockstep.md "Rates": 1 kHz cost 0.25 CPU-s per sim-s)
    stamp_max_lead: 0.01              # s; a command or horizon stamped further ahead of the sim time is rejected
    esc.timeout: 0.1                  # s, realtime: no valid command this long -> esc.timeout_action (0 = off)
    esc.timeout_action: stop          # stop (the motors stop until the next command) | hold
    stamp_max_age: 0.1                # s; a command or horizon stamped further behind the sim time is rejected
    bound.rotor_speed_cmd: inner_node   # the motors take commands from this node only ('' = any publisher)
    watchdog.command_timeout: 5.0       # s wall without a command from it: the run ends as lost (exit 4)
    frame_id.imu: imu_link
    fault.imu_nan: []                 # [start, end, ...] s: IMU samples carry NaN (fault injection)
    fault.mocap_dropout: []           # [start, end, ...] s: no mocap/pose (fault injection)
    fault.rotor_loss: []              # [T, I, FRACTION, ...]: rotor I (1..n) keeps 1 - FRACTION of thrust and drag from T
