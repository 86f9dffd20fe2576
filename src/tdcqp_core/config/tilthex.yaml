# The vehicle description: a fully-actuated hexarotor with fixedly tilted
# propellers, modelled on the platform of the paper (Sec. V-A, [18], [19]).
# This file is the one truth about the vehicle.  The simulator flies it
# (perturbed by a scenario's explicit `mismatch:` block); the controllers
# read it as their nominal model (2).  SI units, body frame FLU, rotor speeds
# in rad/s.  Provenance of every number: src/hexa_sim/README.md.
name: tilthex
mass: 3.05                      # kg, with batteries (paper Sec. V-A)
inertia:                        # kg m^2 about the CoM, body axes
  - [0.0700, 0.0, 0.0]
  - [0.0, 0.0700, 0.0]
  - [0.0, 0.0, 0.1300]
com_offset: [0.0, 0.0, 0.0]     # m, CoM relative to the rotor-plane centre
gravity: 9.81                   # m/s^2
rotors:
  arm_length: 0.39              # m, centre to rotor hub
  azimuth_deg: [0, 60, 120, 180, 240, 300]   # motor 1 on +x_R, counter-clockwise
  tilt_deg: [-20, 20, -20, 20, -20, 20]      # rotation of the thrust axis about the arm
  spin: [1, -1, 1, -1, 1, -1]   # +1: spins counter-clockwise about its thrust axis
  thrust_coefficient: 5.066059e-05 # c_f, N/(rad/s)^2  (= 2.0e-3 N/Hz^2)
  drag_coefficient: 8.612300e-07   # c_tau, Nm/(rad/s)^2 (= 3.4e-5 Nm/Hz^2, c_tau/c_f = 17 mm)
  speed_min: 94.25              # rad/s (15 Hz): ESC idle
  speed_max: 471.24             # rad/s (75 Hz): hover needs ~47 % of max thrust
  time_constant: 0.025          # s, first-order rotor-speed response, spin-up (ESC drives)
  time_constant_down: 0.042     # s, spin-down (mostly drag, little active braking): plausible, not measured
  # the ESC as the controllers know it (their actuator model, tdcqp_core.actuator; the simulator's
  # ESC is sim_node esc.*): estimates, not measured (src/hexa_sim/README.md "Realism" gives the same ones)
  command_delay: 0.002          # s, command transport to the motors: PWM / bus update + the ESC's loop
  max_acceleration: 4000.0      # rad/s^2, |dw/dt| limit: motor torque / rotor + propeller inertia
