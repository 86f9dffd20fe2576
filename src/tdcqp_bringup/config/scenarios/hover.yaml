# Hover: take off to 1 m, hover, land; the true vehicle equals the nominal one
# (no mismatch, no wind), sensors with their default noise.  The smoke test of
# the closed loop: every inner mode must hold position within a few cm here.
#
# A ROS 2 params file: `ros2 run hexa_sim sim_node --ros-args --params-file hover.yaml`
# (and likewise for nmpc_node) starts the scenario by hand; `tdcqp run --scenario hover`
# starts the whole graph with it.  Keys /**/NODE match the node in any namespace.
# Composed from parts/hover.yaml and parts/{realism}.yaml by
# `python -m tdcqp_bringup.scenario_parts`: edit the parts, not this file.
#
# The realism of every scenario: what a real vehicle's sensors, ESCs and rotors add to the
# ideal model (sources and the estimates behind them: src/hexa_sim/README.md "Realism"), and
# the NMPC's latency in the running graph (a parameter of the graph: sim_node's lockstep and
# inner_node's loop take the same).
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
/**/nmpc_node:
  ros__parameters:
    trajectory.type: hover
    trajectory.duration: 5.0           # s of hover after take-off
    trajectory.height: 1.0             # m
