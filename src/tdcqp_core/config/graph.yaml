# Parameters of more than one node of the graph (tdcqp_core.param_spec.GRAPH says what each
# means, its unit and range).  The only place that holds their defaults: each node takes the
# ones it declares (sim_node, nmpc_node, inner_node).  A `/**` block, so that a value set here,
# or in a scenario's `/**` block, reaches every node of the graph; a `/**/NODE` block sets one
# node's own (e.g. sim_node's vehicle_file: the vehicle simulated, not the one flown by).
/**:
  ros__parameters:
    profile: paper                 # paper (Table I, Sec. III-IV exactly) | robust (docs/profiles.md)
    vehicle_file: ""               # '' = tdcqp_core config/tilthex.yaml (the nominal model (2))
    nmpc_period: 0.01              # s, the NMPC's 100 Hz (paper Sec. III)
    horizon_latency: 0.0           # s, NMPC latency d: a horizon stamped t0 applies from t0 + d (scenarios set it)
    lockstep.horizon_gaps: []      # [start, end, ...] s: the NMPC is known to be silent (tdcqp run's faults set it)
    bound.mpc_horizon: nmpc_node   # horizons (and announced gaps) from this node only ('' = any publisher)
    frame_id.world: world
    frame_id.body: base_link
    cpu_affinity: -1               # pin the process to this CPU (docs/realtime.md "Pinning"; -1: off)
    realtime.cpu_dma_latency: -1   # us; hold /dev/cpu_dma_latency at this while running (-1: off)
    realtime.sched_fifo_priority: 0  # the node's real-time thread (and DDS receive threads) under SCHED_FIFO (0: off)
