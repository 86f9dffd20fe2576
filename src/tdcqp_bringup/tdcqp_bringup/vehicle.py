"""vehicle: sim_node and inner_node composed in one process, one executor.

    ros2 run tdcqp_bringup vehicle --ros-args --params-file FILE

FILE holds a block per node (`sim_node:` / `inner_node:`, or `/**/sim_node:` ...): a
parameter given without a node name (`-p name:=value`) reaches both nodes, and the one
that does not know it stops with "unknown parameter".

Why (docs/realtime.md "Processes"): the 1 kHz pair imu -> rotor_speed_cmd stays inside the
process (Fast DDS intra-process delivery: no shared-memory hand-over, no wake-up of a
transport thread in another process), where separate processes pay a cross-process
round trip and two schedulers' worth of wake-ups on every tick.  The topics, their types and
their QoS are those of the separate nodes; a recorder, the NMPC or `ros2 topic echo` in
another process see the same graph.
"""
from __future__ import annotations

import sys

from tdcqp_core.ros.node_util import run_nodes

def main(args=None) -> int:
    from hexa_sim.sim_node import SimNode
    from tdcqp_inner.inner_node import InnerNode
    # built in this order: the inner loop listens to imu before the simulator can start
    return run_nodes((InnerNode, SimNode), "vehicle", args)


if __name__ == "__main__":
    sys.exit(main())
