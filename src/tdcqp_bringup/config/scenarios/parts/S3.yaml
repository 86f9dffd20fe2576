# Scenario 3 - added model mismatch (paper Sec. V-C 3): the chirp of scenario 1 with a 350 g mass hanging on a rope near the CoM, unknown to the controllers (a pendulum).
# parts: realism minimal_mismatch chirp
/**/sim_node:
  ros__parameters:
    # 350 g on a 0.30 m rope, anchored 3 cm below the CoM (paper: 'attached with a rope near the CoM')
    payload.count: 1
    payload.mass: [0.350]
    payload.rope_length: [0.30]
    payload.anchor_x: [0.0]
    payload.anchor_y: [0.0]
    payload.anchor_z: [-0.03]
    payload.radius: [0.03]               # m, the mass as a sphere (ground contact)
