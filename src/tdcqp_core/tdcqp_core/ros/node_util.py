"""Small functions shared by the nodes (rclpy): parameters declared from a
tdcqp_core.param_spec.Spec with descriptors and an on-set callback, throttled
rejection counters (the /diagnostics status: tdcqp_core.ros.diagnostics).

Imported by nodes only; algorithms never import rclpy.
"""
from __future__ import annotations

import math
import time

from rcl_interfaces.msg import ParameterDescriptor

#: history depth of the graph's reliable high-rate writers: a KEEP_LAST writer overwrites
#: samples a slow reader (the recorder on a loaded machine) has not acknowledged yet, so keep
#: 1 s of 1 kHz samples (depth 10 lost 700 of 8000 commands, S4 with both cores busy)
WRITER_DEPTH = 1000


def reliable_qos(depth: int = 10):
    """The graph's QoS (DESIGN.md "Topics"): reliable, keep the last `depth` samples."""
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)


_ROS_TYPE = {"float": "DOUBLE", "int": "INTEGER", "bool": "BOOL", "str": "STRING",
             "float[]": "DOUBLE_ARRAY", "str[]": "STRING_ARRAY"}


def descriptor(field) -> ParameterDescriptor:
    """The ParameterDescriptor of a tdcqp_core.param_spec.Field: fixed type (no dynamic
    typing), description with unit, allowed values and live/read-only, and a
    FloatingPointRange / IntegerRange for scalars so that rclpy itself refuses an
    out-of-range set (an open lower bound is enforced by the on-set callback)."""
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange
    from rclpy.parameter import Parameter
    d = ParameterDescriptor(name=field.name, type=getattr(Parameter.Type, _ROS_TYPE[field.type]).value,
                            description=field.summary(), dynamic_typing=False)
    if field.type == "float" and (field.lo is not None or field.hi is not None):
        lo = -math.inf if field.lo is None else float(field.lo)
        hi = math.inf if field.hi is None else float(field.hi)
        d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    elif field.type == "int" and field.lo is not None and field.hi is not None:
        d.integer_range = [IntegerRange(from_value=int(field.lo), to_value=int(field.hi), step=0)]
    if field.choices:
        d.additional_constraints = f"one of: {field.allowed()}"
    return d


def _to_ros(field, value):
    """A checked value as rclpy takes it (lists for arrays, floats for float fields)."""
    if field.type == "float[]":
        return [float(v) for v in value]
    if field.type == "str[]":
        return [str(v) for v in value]
    if field.type == "float":
        return float(value)
    return value


def declare_spec(node, spec, defaults: dict) -> dict:
    """Declare every parameter of `spec` (tdcqp_core.param_spec.Spec) with its default from
    `defaults` (the package's config YAML) and its descriptor; return the values in effect,
    checked and converted (tuples for arrays).

    A value given at start-up (params file, -p) is checked by the spec first, so a bad one
    stops the node with the spec's message (ValueError) rather than rclpy's; an integer
    where a float is declared is taken as that float (YAML `9` for `9.0`).  Unknown
    overrides are an error (reject_unknown_overrides).
    """
    from rclpy.parameter import Parameter
    overrides = getattr(node, "_parameter_overrides", {})
    reject_unknown_overrides(node, spec.names())
    values = {}
    for field in spec:
        if field.name not in defaults:
            raise ValueError(f"{node.get_name()}: parameter '{field.name}' has no default in the package's config file")
        default = field.check(defaults[field.name])
        if field.name in overrides:
            given = overrides[field.name].value
            if given is None and field.type.endswith("[]"):
                given = []            # rcl reads `[]` in a params file as "not set"
            given = field.check(given)
            overrides[field.name] = Parameter(field.name, value=_to_ros(field, given))
        desc = descriptor(field)
        ros_default = _to_ros(field, default)
        if isinstance(ros_default, list) and not ros_default:
            param = node.declare_parameter(field.name, getattr(Parameter.Type, _ROS_TYPE[field.type]), desc)
            value = param.value if param.type_ != Parameter.Type.NOT_SET else []
        else:
            value = node.declare_parameter(field.name, ros_default, desc).value
        values[field.name] = field.check(list(value) if isinstance(value, (list, tuple)) or hasattr(value, "tolist")
                                         else value)
    return values


def reject_unknown_overrides(node, declared) -> None:
    """Raise ValueError if the user set parameters this node does not know."""
    overrides = node._parameter_overrides if hasattr(node, "_parameter_overrides") else {}
    known = set(declared) | {"use_sim_time", "start_type_description_service"}
    unknown = sorted(k for k in overrides if k not in known and not k.startswith("qos_overrides."))
    if unknown:
        raise ValueError(f"{node.get_name()}: unknown parameter(s) {unknown}; known: {sorted(declared)}")


class LiveParameters:
    """The on-set-parameters callback of a node, from its Spec.

    A runtime set (`ros2 param set`, the set_parameters service) of a `live` parameter is
    checked by the Field and then by `build(values)`, the same rules as at start-up (a
    ValueError refuses the whole set with its message); what `build` returns is handed to
    the node by `take()` at its next tick boundary.  A set of any other parameter is
    refused: "read-only while running: restart the node".  Integers given for float
    parameters are taken as floats (pre-set callback), other type changes are refused by
    rclpy (types are fixed).  Counters: `counts` (accepted, refused).
    """

    def __init__(self, node, spec, values: dict, build):
        from tdcqp_core.param_spec import READ_ONLY_REASON
        self.node, self.spec, self.values, self.build = node, spec, dict(values), build
        self._read_only = READ_ONLY_REASON
        self._pending = None
        self.counts = {"accepted": 0, "refused": 0}
        node.add_pre_set_parameters_callback(self._coerce)
        node.add_on_set_parameters_callback(self._on_set)

    def _coerce(self, params: list) -> list:
        from rclpy.parameter import Parameter
        out = []
        for p in params:
            f = self.spec.fields.get(p.name)
            if f is not None and f.type == "float" and p.type_ == Parameter.Type.INTEGER:
                p = Parameter(p.name, value=float(p.value))
            elif f is not None and f.type == "float[]" and p.type_ == Parameter.Type.INTEGER_ARRAY:
                p = Parameter(p.name, value=[float(v) for v in p.value])
            out.append(p)
        return out

    def _refuse(self, reason: str):
        from rcl_interfaces.msg import SetParametersResult
        self.counts["refused"] += 1
        self.node.get_logger().warning(f"parameter set refused: {reason}")
        return SetParametersResult(successful=False, reason=reason)

    def _on_set(self, params: list):
        from rcl_interfaces.msg import SetParametersResult
        changes = {}
        for p in params:
            if p.name == "use_sim_time":
                continue                      # rclpy's own; never set by tdcqp at runtime
            f = self.spec.fields.get(p.name)
            if f is None or not f.live:
                return self._refuse(f"parameter '{p.name}': {self._read_only}")
            value = p.value
            changes[p.name] = list(value) if hasattr(value, "tolist") or isinstance(value, (list, tuple)) else value
        if not changes:
            return SetParametersResult(successful=True)
        try:
            checked = self.spec.check(changes)
            candidate = {**self.values, **checked}
            built = self.build(candidate)
        except ValueError as e:
            return self._refuse(str(e))
        self.values = candidate
        self._pending = built
        self.counts["accepted"] += 1
        from tdcqp_core.param_spec import plain
        self.node.get_logger().info("parameters set (applied at the next tick): " + ", ".join(
            f"{k} = {plain(v)}" for k, v in checked.items()))
        return SetParametersResult(successful=True)

    def take(self):
        """What `build` made of the latest accepted set, once (None if nothing new)."""
        built, self._pending = self._pending, None
        return built


class RejectCounter:
    """Counts rejected (or otherwise anomalous) inputs by reason and logs at most once per
    `period` s per reason (WARN).

    `reject(reason, detail, *values)`: `detail` may hold `{}` fields filled with `values`
    printed as plain numbers (tdcqp_core.param_spec.plain: `nan`, `[1.0, 2.0]`, never
    `np.float64(nan)`); the text is only built when a line is logged."""

    def __init__(self, logger, period: float = 1.0, verb: str = "rejected"):
        self.logger = logger
        self.period = period
        self.verb = verb
        self.counts: dict[str, int] = {}
        self._last: dict[str, float] = {}

    def reject(self, reason: str, detail: str, *values) -> None:
        self.counts[reason] = self.counts.get(reason, 0) + 1
        now = time.monotonic()
        if now - self._last.get(reason, -1e9) >= self.period:
            self._last[reason] = now
            if values:
                from tdcqp_core.param_spec import plain
                detail = detail.format(*(plain(v) for v in values))
            self.logger.warning(f"{self.verb} {reason} (#{self.counts[reason]}): {detail}")

    @property
    def total(self) -> int:
        return sum(self.counts.values())


class GraphWatch:
    """What a node sees of the graph around it that it cannot reject message by message.

    * More than one publisher on a topic the node obeys (a second NMPC, a stray
      `ros2 topic pub`): `check()` (called from the node's 1 s diagnostics timer) counts
      it (`second_publisher.<topic>`) and warns, naming every publishing node, at most
      every `period` s, and says how the node chooses between them (`policy`).
    * /clock going backwards (use_sim_time nodes): an rclpy time-jump callback counts it
      (`clock_backwards`) and warns with the two times.  The nodes' control runs on the
      stamps of the messages that drive them (the IMU tick, the odometry), not on /clock,
      so the vehicle is not affected; the count says that something is wrong.
    """

    def __init__(self, node, topics: dict, period: float = 10.0):
        self.node = node
        self.topics = dict(topics)            # topic -> policy text
        self.period = period
        self.counts: dict[str, int] = {}
        self._last_warn: dict[str, float] = {}
        self._jump_handle = None
        if node.get_parameter("use_sim_time").value:
            from rclpy.clock import JumpThreshold
            from rclpy.duration import Duration
            threshold = JumpThreshold(min_forward=None, min_backward=Duration(nanoseconds=-1), on_clock_change=False)
            self._jump_handle = node.get_clock().create_jump_callback(threshold, post_callback=self._on_jump)

    def _on_jump(self, jump) -> None:
        self.counts["clock_backwards"] = self.counts.get("clock_backwards", 0) + 1
        dt = jump.delta.nanoseconds * 1e-9
        now = self.node.get_clock().now().nanoseconds * 1e-9
        self.node.get_logger().warning(
            f"/clock jumped backwards by {-dt:.6f} s (to {now:.6f} s; #{self.counts['clock_backwards']}): "
            f"a second clock publisher or a restarted simulator; control runs on message stamps")

    def check(self) -> None:
        for topic, policy in self.topics.items():
            infos = self.node.get_publishers_info_by_topic(self._resolve(topic))
            if len(infos) <= 1:
                continue
            key = f"second_publisher.{topic}"
            self.counts[key] = self.counts.get(key, 0) + 1
            now = time.monotonic()
            if now - self._last_warn.get(key, -1e9) >= self.period:
                self._last_warn[key] = now
                names = sorted(f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in infos)
                self.node.get_logger().warning(f"{len(infos)} publishers on {topic}: {', '.join(names)}; {policy}")

    def _resolve(self, topic: str) -> str:
        return self.node.resolve_topic_name(topic)


def watch_graph(node, topics) -> GraphWatch:
    """GraphWatch for `topics` ({topic: policy} or a sequence: the default policy)."""
    if not isinstance(topics, dict):
        topics = {t: "each message passes the same checks and the newest stamp is used" for t in topics}
    return GraphWatch(node, topics)


def hold_cpu_dma_latency(node, us: int):
    """The node's realtime.cpu_dma_latency request (tdcqp_core.rtclock.CpuDmaLatency), logged
    unless off; a refused one is a warning (the node runs on without it).  Close it on destroy."""
    from tdcqp_core.rtclock import CpuDmaLatency
    req = CpuDmaLatency(us)
    if req.status.startswith("refused"):
        node.get_logger().warning(f"realtime.cpu_dma_latency {us} us: {req.status}; running without it")
    elif req.status != "off":
        node.get_logger().info(f"realtime.cpu_dma_latency: {req.status} (machine-wide while this node runs)")
    return req


def take_sched_fifo(node, priority: int, thread: str) -> str:
    """The node's realtime.sched_fifo_priority: the calling thread (the one that builds the node
    spins it, run_node) and Fast DDS's receive threads under SCHED_FIFO, logged; its status
    ("off", "priority P" or "refused: ...").  `thread` says what that thread does, for the log."""
    from tdcqp_core.rtclock import set_sched_fifo, set_sched_fifo_threads
    if priority <= 0:
        return "off"
    status = set_sched_fifo(priority)
    dds = set_sched_fifo_threads(priority)
    node.get_logger().info(f"{thread}: SCHED_FIFO {status}; also {', '.join(dds) or 'no DDS thread'}")
    return status


def make_executor(kind: str | None = None, context=None):
    """The executor for tdcqp's nodes: 'events' (rclpy.experimental.EventsExecutor),
    'single' (SingleThreadedExecutor) or 'multi' (MultiThreadedExecutor, for comparison);
    default from $TDCQP_EXECUTOR, else events.
    See docs/architecture.md "Executors" for the measurement behind the default."""
    import os
    import rclpy.executors
    kind = kind or os.environ.get("TDCQP_EXECUTOR", "events")
    if kind == "events":
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    if kind == "single":
        return rclpy.executors.SingleThreadedExecutor(context=context)
    if kind == "multi":
        return rclpy.executors.MultiThreadedExecutor(context=context)
    raise ValueError(f"executor {kind!r}: allowed events, single, multi")


def spin_node(node, executor=None, until=lambda: False) -> None:
    """Spin one node until its context shuts down or `until()` is true (spin_nodes)."""
    spin_nodes((node,), executor, until)


def spin_nodes(nodes, executor=None, until=lambda: False) -> None:
    """Spin `nodes` (one context) in one executor until the context shuts down or `until()`
    is true.

    spin_once in a loop, not spin(): rclpy 7.1's EventsExecutor.spin() was seen
    here to busy-wait at 100 % of a core and to ignore SIGINT/SIGTERM.
    """
    context = nodes[0].context
    executor = executor or make_executor(context=context)
    for node in nodes:
        executor.add_node(node)
    try:
        while context.ok() and not until():
            executor.spin_once(timeout_sec=0.1)
        for _ in range(10 if len(nodes) > 1 and context.ok() else 0):
            # composed: the others answer what the node that ended the spin sent last (the
            # simulator's last IMU sample is already queued for the inner loop)
            executor.spin_once(timeout_sec=0.01)
    finally:
        for node in nodes:
            executor.remove_node(node)
        executor.shutdown()


def init_undiscoverable(args, context) -> None:
    """rclpy.init of `context` with DDS discovery off (ROS_AUTOMATIC_DISCOVERY_RANGE=OFF, read
    when the context's participant is made): its nodes match no one else's, whatever runs on
    the same domain (a bench, the direct engine).  The environment is restored at once."""
    import os

    import rclpy
    saved = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE")
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "OFF"
    try:
        rclpy.init(args=args, context=context)
    finally:
        if saved is None:
            del os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"]
        else:
            os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = saved


def run_node(node_class, name: str, args=None) -> int:
    """The `main` of a tdcqp node: init, build, spin until SIGINT/SIGTERM, clean shutdown
    (run_nodes with one node)."""
    return run_nodes((node_class,), name, args)


def run_nodes(node_classes, name: str, args=None) -> int:
    """The `main` of a process of tdcqp nodes (one, or several composed in one executor):
    init, build each, spin until SIGINT/SIGTERM, clean shutdown.

    SIGINT/SIGTERM end the spin (our handler, not rclpy's, so that the context is still
    up): every node then publishes its final /diagnostics (its published-message counts, so
    a recorder can prove it lost nothing) before it is destroyed.  A bad parameter
    (ValueError from a node's validation) is printed with the process's name and exits 2;
    a clean stop exits 0.  A node with an `exit_code` property ends the spin by itself when
    that is no longer None (sim_node: its run finished, crashed or failed) and the process
    exits with it, each node's `final_log_line()` (if any) the last line it logs.
    The nodes are built in order by the thread that spins them (inner_node's SCHED_FIFO
    applies to that thread).
    """
    import signal
    import sys

    import rclpy
    from rclpy.signals import SignalHandlerOptions
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, frame: stop.append(signum))
    code, nodes = 0, []
    try:
        for node_class in node_classes:
            nodes.append(node_class())
        ending = [n for n in nodes if hasattr(n, "exit_code")]
        ended = lambda: next((n.exit_code for n in ending if n.exit_code is not None), None)  # noqa: E731
        spin_nodes(nodes, until=lambda: bool(stop) or ended() is not None)
        from rclpy.duration import Duration
        for node in nodes:
            if hasattr(node, "publish_diagnostics"):
                node.publish_diagnostics()
        for node in nodes:
            for pub in node.publishers:   # every message sent (the last tick's too) reaches its readers
                pub.wait_for_all_acked(Duration(seconds=1.0))
        if ended() is not None:
            code = ended()
        for node in nodes:
            if hasattr(node, "final_log_line"):
                node.get_logger().info(node.final_log_line())
    except ValueError as e:
        print(f"{name}: {e}", file=sys.stderr)
        code = 2
    finally:
        for node in reversed(nodes):
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return code


def take_all(subscription):
    """Every message queued on a raw `subscription` of a node no executor spins, as
    (serialized bytes, message info: source_timestamp, received_timestamp, ... in ns).  The way
    to get the info: rclpy 7.1's EventsExecutor fails on raw callbacks that take it."""
    with subscription.handle:
        take = subscription.handle.take_message
        while (taken := take(subscription.msg_type, True)) is not None:
            yield taken
