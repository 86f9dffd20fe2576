# Sweep variant (config/sweeps/calibration.yaml): the LITERATURE thrust coefficient.
# c_f = 5.9e-4 N/Hz^2 (the LAAS Tilt-Hex figure src/hexa_sim/README.md quotes) instead of the
# calibrated 2.0e-3 (3.4x); the speed limits scaled by sqrt(3.39) = 1.841 so that idle and top
# thrust per rotor stay the same (at the Tilt-Hex's own ~100 Hz top speed the 3.05 kg vehicle
# would hover at ~90 % of its thrust: not flyable with margin); the yaw drag ratio c_tau/c_f
# kept; inertia diag(0.070, 0.070, 0.130) is the mass-breakdown estimate of that README
# (six 0.12 kg motor+ESC+prop at 0.39 m plus the central stack), which is what the calibrated
# file has too.  Given to all three nodes: plant and nominal model alike; Table I's gains
# unchanged, so r = c_f / (M gbar) drops 3.4x (z 0.32, roll 0.28, yaw 0.15).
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
  thrust_coefficient: 1.494488e-05 # c_f, N/(rad/s)^2  (= 5.9e-4 N/Hz^2, literature)
  drag_coefficient: 2.540629e-07   # c_tau, Nm/(rad/s)^2 (c_tau/c_f = 17 mm kept)
  speed_min: 173.52             # rad/s (27.6 Hz): the same idle thrust
  speed_max: 867.61             # rad/s (138 Hz): the same top thrust
  time_constant: 0.025          # s, first-order rotor-speed response, spin-up (ESC drives)
  time_constant_down: 0.042     # s, spin-down (mostly drag, little active braking): plausible, not measured
