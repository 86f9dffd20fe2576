# Scenario 4 - heavy mismatch and saturation (paper Sec. V-C 4): the chirp of scenario 1 with two pendulum masses unknown to the controllers: 300 g slightly below the CoM and 220 g on the arm of motor 1 (on +x_R), which pull and twist the frame.
# parts: realism minimal_mismatch chirp
/**/sim_node:
  ros__parameters:
    # 300 g slightly below the CoM, 220 g on the arm of motor 1 (paper Fig. 5(a))
    payload.count: 2
    payload.mass: [0.300, 0.220]
    payload.rope_length: [0.25, 0.20]
    payload.anchor_x: [0.0, 0.20]
    payload.anchor_y: [0.0, 0.0]
    payload.anchor_z: [-0.06, -0.02]
    payload.radius: [0.03, 0.03]         # m, the masses as spheres (ground contact)
