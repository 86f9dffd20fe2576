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
/**/sim_node:
  ros__parameters:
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
