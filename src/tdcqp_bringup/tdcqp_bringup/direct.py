"""The direct engine: the graph's own nodes stepped in lockstep without DDS.

`tdcqp run --engine direct` (and `tdcqp table2`, `tdcqp sweep` by default).  The same
SimNode, InnerNode and NmpcNode objects as the graph, built from the same parameter files in
an rclpy context, exchange the same serialized messages (the same CDR bytes, stamps and
latencies, the same lockstep gates, fusion delay and faults): only the transport differs.
Every publisher's `publish` is replaced by a hand-over to an in-memory FIFO, and each message
is delivered by calling the callback of every subscription of its topic, one message at a
time, in the order it was published; no executor spins, no timer fires, DDS carries nothing.
The lockstep protocol (tdcqp_core.lockstep) makes a flight independent of the order and
timing of delivery, so a direct flight is the graph's flight bit for bit
(tests/integration/test_direct.py flies both and compares metrics.json and timeseries.npz).

What only exists between processes or on a wall clock is not here and is refused when asked:
realtime clock, nmpc_kill (a process dies), link_down (a link between two hosts), a bag's
DDS receive times (horizon_latency_ms is 0: no transport).  The RunMonitor is fed the topics
it takes in a graph run (RunMonitor.taken), so metrics.json, timeseries.npz and a recorded
bag come from the same code as the graph's.
"""
from __future__ import annotations

import time
from collections import deque

#: faults that exist only between processes or hosts (tdcqp_bringup.faults.FAULTS)
GRAPH_ONLY_FAULTS = ("nmpc_kill", "link_down")


class DirectError(RuntimeError):
    pass


def check_direct(cfg) -> None:
    """ValueError if `cfg` asks for something only the ROS 2 graph has."""
    if cfg.clock != "lockstep":
        raise ValueError(f"--engine direct steps in lockstep; clock {cfg.clock} needs the graph (--engine graph)")
    graph_only = sorted({f.name for f in cfg.faults if f.name in GRAPH_ONLY_FAULTS})
    if graph_only:
        raise ValueError(f"fault {', '.join(graph_only)} exists only between processes: --engine graph")
    if cfg.pin or cfg.sched_fifo or cfg.cpu_dma_latency >= 0:
        raise ValueError("--pin, --sched-fifo and --cpu-dma-latency place or schedule the graph's processes: "
                         "--engine graph")


class Bus:
    """An in-memory transport: topic (resolved name) -> the callbacks of its subscriptions.

    `publish` queues; `run_until` delivers in publication order (a callback that publishes
    queues behind what is already waiting, as a DDS reader's queue would take it)."""

    def __init__(self):
        self.queue: deque = deque()
        self.routes: dict[str, list] = {}

    def attach_publishers(self, node) -> None:
        for pub in node.publishers:
            pub.publish = self._publisher(pub.topic_name)

    def _publisher(self, topic: str):
        append = self.queue.append

        def publish(msg) -> None:
            append((topic, msg))
        return publish

    def attach_subscriptions(self, node) -> None:
        from rclpy.serialization import deserialize_message
        for sub in node.subscriptions:
            cb = sub.callback
            if sub.raw and not _takes_info(cb):
                handler = cb
            elif sub.raw:
                handler = (lambda cb: lambda raw: cb(raw, NO_TRANSPORT))(cb)
            else:   # a message-object subscription (the nodes' TimeSource on /clock)
                handler = (lambda cb, t: lambda raw: cb(deserialize_message(raw, t)))(cb, sub.msg_type)
            self.routes.setdefault(sub.topic_name, []).append(handler)

    def route(self, topic: str, handler) -> None:
        self.routes.setdefault(topic, []).append(handler)

    def run_until(self, done) -> None:
        """Deliver until `done()`; DirectError if nothing is left to deliver before that (a
        lockstep that would need a timer or a message from outside)."""
        from rclpy.serialization import serialize_message
        queue, routes, popleft = self.queue, self.routes, self.queue.popleft
        while not done():
            if not queue:
                raise DirectError("lockstep stalled: no message in flight")
            topic, msg = popleft()
            handlers = routes.get(topic)
            if handlers:
                if not isinstance(msg, bytes):
                    msg = serialize_message(msg)
                for h in handlers:
                    h(msg)

    def flush(self) -> None:
        """Deliver what is left (the final reports)."""
        self.run_until(lambda: not self.queue)


def _from_the_bound_node(topic: str, raw: bytes, gid: bytes | None = None) -> bool:
    return True


#: the message info of a delivery without transport: sent and received at once
NO_TRANSPORT = {"source_timestamp": 0, "received_timestamp": 0}


def _takes_info(callback) -> bool:
    """Does a subscription's callback take (message, message info)? (rclpy's own test of it)"""
    import inspect
    try:
        inspect.signature(callback).bind(object())
        return False
    except TypeError:
        return True


def run_direct(cfg, overrides, bag, wall_timeout: float, stop) -> dict:
    """One lockstep flight of `cfg` by the direct engine; the result dict run_metrics.make_metrics
    takes (as the graph in one process returns it)."""
    import rclpy
    from rclpy.context import Context
    from hexa_sim.sim_node import STATE_RUNNING, SimNode
    from tdcqp_inner.inner_node import InnerNode
    from tdcqp_nmpc.nmpc_node import NmpcNode
    from tdcqp_core.ros.node_util import init_undiscoverable
    from tdcqp_bringup.runner import _ros_args, _start_monitor

    check_direct(cfg)
    context = Context()
    init_undiscoverable(["tdcqp"] + _ros_args(cfg, overrides), context)   # DDS carries nothing here
    cpu_start = time.process_time()
    nodes = []
    interrupted = False
    try:
        monitor, kw = _start_monitor(cfg, bag, context)
        nodes.append(monitor)
        nmpc, inner, sim = NmpcNode(**kw), InnerNode(**kw), SimNode(**kw)
        nodes += [nmpc, inner, sim]
        bus = Bus()
        for n in (nmpc, inner, sim):
            # every message on the bus is the graph's own nodes': each comes from the node the
            # receiver is bound to (there is no DDS sender to look up: nothing else can publish)
            n.from_bound_sender = _from_the_bound_node
            bus.attach_publishers(n)
            bus.attach_subscriptions(n)
        for name, cb in monitor.taken_callbacks().items():
            bus.route(monitor.resolved[name], (lambda cb: lambda raw: cb(raw, NO_TRANSPORT))(cb))
        t_end = time.monotonic() + wall_timeout
        sim.clock_driver.start()          # lockstep (check_direct): tick 1 at once
        clock = time.monotonic
        checks = [0]

        def done() -> bool:
            if sim.state != STATE_RUNNING:
                return True
            checks[0] += 1
            if checks[0] & 0x3FF:      # the wall clock and the signals every 1024 deliveries
                return False
            return clock() >= t_end or stop.stop
        try:
            bus.run_until(done)
        except KeyboardInterrupt:
            interrupted = True
        interrupted = interrupted or stop.stop
        inner.publish_diagnostics()   # the inner loop's final counts, in the bag too (tdcqp report)
        nmpc.publish_diagnostics()
        bus.flush()
        return {"monitor": monitor, "sim": sim.summary(), "interrupted": interrupted,
                "cpu_start": cpu_start, "engine": "direct",
                "node_summaries": {"inner_node": inner.summary(), "nmpc_node": nmpc.summary()},
                "failed_nodes": []}
    finally:
        if nodes:
            nodes[0].close()   # the monitor: close the bag
        for n in nodes:
            n.destroy_node()
        rclpy.shutdown(context=context)
