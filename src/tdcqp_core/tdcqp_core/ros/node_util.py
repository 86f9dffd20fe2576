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
    FloatingPointRange / IntegerRange (`ros2 param describe`: "Min value", "Max value") so
    that rclpy itself refuses an out-of-range scalar set (a list's entries and an open lower
    bound are checked by the on-set callback, LiveParameters)."""
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange
    from rclpy.parameter import Parameter
    d = ParameterDescriptor(name=field.name, type=getattr(Parameter.Type, _ROS_TYPE[field.type]).value,
                            description=field.summary(), dynamic_typing=False)
    if field.type in ("float", "float[]") and (field.lo is not None or field.hi is not None):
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
    """Raise ValueError if the user set parameters this node does not know.  A parameter of the
    graph (tdcqp_core.param_spec.GRAPH) is known to every node: a `/**` block of a params file
    gives it to each node, and those that do not declare it ignore it."""
    from tdcqp_core.param_spec import GRAPH
    overrides = node._parameter_overrides if hasattr(node, "_parameter_overrides") else {}
    known = set(declared) | set(GRAPH.names()) | {"use_sim_time", "start_type_description_service"}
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
            f = self.spec.fields.get(p.name)   # use_sim_time (rclpy's own) is not live: refused too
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
        # every message sent (the last tick's too) reaches its readers: 1 s for all of them (a reader
        # that died, whose acks never come, must not hold each publisher's wait in turn)
        t_end = time.monotonic() + 1.0
        for node in nodes:
            for pub in node.publishers:
                pub.wait_for_all_acked(Duration(seconds=max(0.0, t_end - time.monotonic())))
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


# --- who sent it: a control input bound to one publishing node ------------------------------
class RclTake:
    """rcl_take_serialized_message through ctypes: the serialized message *and* the publisher's
    gid (rmw_message_info_t.publisher_gid), which rclpy 7.1's take_message drops (its message
    info has the timestamps and sequence numbers only).  One per process (`get`)."""

    _instance = None

    def __init__(self):
        import ctypes
        import ctypes.util
        import os
        c = ctypes

        class Allocator(c.Structure):
            _fields_ = [("allocate", c.c_void_p), ("deallocate", c.c_void_p), ("reallocate", c.c_void_p),
                        ("zero_allocate", c.c_void_p), ("state", c.c_void_p)]

        class Uint8Array(c.Structure):          # rcl_serialized_message_t
            _fields_ = [("buffer", c.POINTER(c.c_uint8)), ("buffer_length", c.c_size_t),
                        ("buffer_capacity", c.c_size_t), ("allocator", Allocator)]

        class Gid(c.Structure):                 # rmw_gid_t (RMW_GID_STORAGE_SIZE 16 in Jazzy)
            _fields_ = [("implementation_identifier", c.c_char_p), ("data", c.c_uint8 * 16)]

        class MessageInfo(c.Structure):         # rmw_message_info_t
            _fields_ = [("source_timestamp", c.c_int64), ("received_timestamp", c.c_int64),
                        ("publication_sequence_number", c.c_uint64), ("reception_sequence_number", c.c_uint64),
                        ("publisher_gid", Gid), ("from_intra_process", c.c_bool)]

        def load(name):
            for d in filter(None, (os.environ.get("VIRTUAL_ENV"), os.environ.get("AMENT_PREFIX_PATH", "").split(":")[0],
                                   "/opt/ros/jazzy")):
                path = os.path.join(d, "lib", f"lib{name}.so")
                if os.path.exists(path):
                    return c.CDLL(path)
            return c.CDLL(ctypes.util.find_library(name) or f"lib{name}.so")   # already loaded by rclpy

        self.c = c
        self.rcl, self.rcutils = load("rcl"), load("rcutils")
        self.Uint8Array, self.MessageInfo, self.Allocator = Uint8Array, MessageInfo, Allocator
        self.rcutils.rcutils_get_default_allocator.restype = Allocator
        self.rcutils.rcutils_uint8_array_init.argtypes = [c.POINTER(Uint8Array), c.c_size_t, c.POINTER(Allocator)]
        self.rcutils.rcutils_uint8_array_fini.argtypes = [c.POINTER(Uint8Array)]
        self.rcl.rcl_take_serialized_message.argtypes = [c.c_void_p, c.POINTER(Uint8Array), c.POINTER(MessageInfo),
                                                         c.c_void_p]

    @classmethod
    def get(cls) -> "RclTake":
        if cls._instance is None:
            cls._instance = cls()
        return cls._instance

    def buffer(self, capacity: int = 4096):
        buf = self.Uint8Array()
        alloc = self.rcutils.rcutils_get_default_allocator()
        if self.rcutils.rcutils_uint8_array_init(self.c.byref(buf), capacity, self.c.byref(alloc)) != 0:
            raise RuntimeError("rcutils_uint8_array_init failed")
        return buf, self.MessageInfo()

    def take(self, handle, buf, info):
        """(bytes, gid bytes, received_timestamp ns, source_timestamp ns) of the next message
        queued on `handle` (an rclpy C++ Subscription), or None."""
        with handle:
            ret = self.rcl.rcl_take_serialized_message(handle.pointer, self.c.byref(buf), self.c.byref(info), None)
        if ret != 0:        # RCL_RET_SUBSCRIPTION_TAKE_FAILED: nothing queued (any other: nothing taken either)
            return None
        return (self.c.string_at(buf.buffer, buf.buffer_length), bytes(info.publisher_gid.data),
                int(info.received_timestamp), int(info.source_timestamp))


def message_waiter(handle, context):
    """`wait(timeout_ns)`, which returns once a message is queued on the subscription `handle`
    (rclpy Subscription.handle) or after `timeout_ns`, and leaves the message for the caller to
    take (RclTake: with its publisher's gid); no executor, the GIL released while it waits.

    The one place rclpy's private wait set (rclpy.impl.implementation_singleton's WaitSet) is
    used for it: rclpy 7.1 has no public call that waits for a subscription without taking its
    message.  Its public waits take the message themselves, through a take whose message info
    has no publisher gid (Executor.spin_once, wait_for_ready_callbacks, wait_for_message, which
    also makes a subscription per call).  A public Waitable that adds the subscription to an
    executor's wait set still calls that private WaitSet's add_subscription, and the executor
    rebuilds its wait set on each call: spin_once over a node holding only such a Waitable cost
    110-150 us of the thread's CPU per call, this wait 30-35 us (timeout 0, nothing queued,
    load average 13 on 2 cores), in the realtime clock thread's 1 ms tick."""
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
    wait_set = _rclpy.WaitSet(1, 0, 0, 0, 0, 0, context.handle)

    def wait(timeout_ns: int) -> None:
        wait_set.clear_entities()
        wait_set.add_subscription(handle)
        wait_set.wait(timeout_ns)
    return wait


class SenderTap:
    """A second reader of a topic, beside the node's own subscription, that takes each message
    with its publisher's gid (`RclTake`).  It is an rcl subscription of the node that no
    executor knows of (not in node.subscriptions): the executor takes the node's subscription
    and calls its callback as usual; that callback asks `sender_of(raw)` for the gid of the
    message with those bytes, which this reader got too (both readers receive every sample;
    the tap's copy may come a moment later: it waits for it up to `wait` s)."""

    def __init__(self, node, msg_type, topic: str, qos, wait: float = 0.2):
        import copy
        # rclpy's private API: a reader the executor does not know of (not in node.subscriptions)
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
        from rclpy.type_support import check_is_valid_msg_type
        check_is_valid_msg_type(msg_type)     # imports its type support, as create_subscription does
        self._take = RclTake.get()
        qos = copy.copy(qos)
        qos.depth = max(qos.depth, WRITER_DEPTH)   # it is emptied only when asked: keep every copy until then
        with node.handle:
            self.handle = _rclpy.Subscription(node.handle, msg_type, topic, qos.get_c_qos_profile())
        self._buf, self._info = self._take.buffer()
        self._wait_for_message = message_waiter(self.handle, node.context)
        self.wait = wait
        self._queue = []                  # (bytes, gid) taken and not yet asked for, oldest first

    def _drain(self) -> None:
        while (m := self._take.take(self.handle, self._buf, self._info)) is not None:
            self._queue.append(m[:2])
        if len(self._queue) > 256:        # messages the node's own reader never delivered (it keeps fewer)
            del self._queue[:-256]

    def sender_of(self, raw: bytes):
        """The gid (16 bytes) of the publisher of the message `raw`, None if this reader has not
        seen it within `wait` s.  Identical bytes from two publishers: the older copy's gid."""
        raw = bytes(raw)
        deadline = None
        self._drain()                     # first: what has queued since (one empty take when nothing has)
        while True:
            for i, (data, gid) in enumerate(self._queue):
                if data == raw:
                    # only this one: two publishers' messages may reach the two readers in either order
                    del self._queue[i]
                    return gid
            self._drain()
            if any(data == raw for data, _ in self._queue):
                continue
            now = time.monotonic()
            deadline = deadline or now + self.wait
            if now >= deadline:
                return None
            self._wait_for_message(int((deadline - now) * 1e9))

    def destroy(self) -> None:
        self.handle.destroy_when_not_in_use()
        self._take.rcutils.rcutils_uint8_array_fini(self._take.c.byref(self._buf))


def _node_fqn(namespace: str, name: str) -> str:
    return f"{namespace.rstrip('/')}/{name}"


class BoundSenders:
    """Control inputs a node obeys only from one publishing node (docs/faults-and-failsafes.md "Who may command",
    "one publisher per control topic").

    `bind(topic, node_name)`: messages on `topic` are taken only from the publisher of the node
    named `node_name` (relative: in this node's namespace; '' = from any publisher).  The gid of
    each message's publisher comes from DDS (SenderTap, or `check_gid` for a reader the node
    takes itself); it is resolved to a node name by the ROS graph (get_publishers_info_by_topic)
    and the first gid of the bound node's name is kept: a second publisher of the same name is
    refused too, until the first one has left the graph.  Any other sender is rejected before
    the message reaches the node's handler: counted per sender (`counts`, in /diagnostics as
    `foreign_senders.<topic>.<node>`) and logged once per sender with its node name."""

    def __init__(self, node, taker: str = "this node takes"):
        self.node = node
        self.taker = taker                      # who refuses, in the log line
        self.bound: dict[str, str] = {}         # topic -> fully qualified node name ('' = any)
        self.taps: dict[str, SenderTap] = {}
        self.gid: dict[str, bytes] = {}         # topic -> the bound publisher's gid, once seen
        self._names: dict[bytes, str] = {}      # gid -> node name (resolved in the graph)
        self.counts: dict[str, dict[str, int]] = {}
        self._logged: set = set()

    def resolve(self, node_name: str) -> str:
        if not node_name or node_name.startswith("/"):
            return node_name
        return _node_fqn(self.node.get_namespace(), node_name)

    def bind(self, topic: str, bound_to: str) -> None:
        """Bind `topic` without a tap: the node takes it itself with the gid (RclTake) and asks
        `check_gid`."""
        self.bound[topic] = self.resolve(bound_to)

    def subscribe(self, msg_type, topic: str, handler, qos, bound_to: str):
        """The node's raw subscription of `topic` whose callback passes only what the bound node
        sent: `node.from_bound_sender(topic, raw)` first (the node's one place for it), then
        `handler(raw)`."""
        self.bind(topic, bound_to)
        if self.bound[topic]:
            self.taps[topic] = SenderTap(self.node, msg_type, topic, qos)
        def on_message(raw):
            if self.node.from_bound_sender(topic, raw):
                handler(raw)
        return self.node.create_subscription(msg_type, topic, on_message, qos, raw=True)

    def check(self, topic: str, raw) -> bool:
        """Did `raw` on `topic` come from the bound node? (True if the topic is not bound)"""
        tap = self.taps.get(topic)
        if tap is None:
            return True
        return self.check_gid(topic, tap.sender_of(raw))

    def check_gid(self, topic: str, gid) -> bool:
        bound = self.bound.get(topic, "")
        if not bound:
            return True
        if gid is not None and gid == self.gid.get(topic):
            return True
        name = self.name_of(topic, gid)
        if name == bound:
            locked = self.gid.get(topic)
            if locked is None or not self._in_graph(topic, locked):
                self.gid[topic] = gid          # the bound node's publisher, from now on
                return True
            name = f"{name} (a second publisher of that name)"
        self._reject(topic, name)
        return False

    def name_of(self, topic: str, gid) -> str:
        if gid is None:
            return "an unidentified publisher"
        name = self._names.get(gid) if self.resolved(topic, gid) else None
        return name or f"a publisher not (yet) in the ROS graph (gid {gid.hex()})"

    def resolved(self, topic: str, gid) -> bool:
        """Is the node of the publisher `gid` known (asking the graph if not yet)?  Until its node's
        discovery information has come, rmw_fastrtps lists an endpoint under _NODE_NAME_UNKNOWN_."""
        if gid in self._names:
            return True
        for info in self.node.get_publishers_info_by_topic(self.node.resolve_topic_name(topic)):
            if "_NODE_NAME_UNKNOWN_" not in info.node_name and "_NODE_NAMESPACE_UNKNOWN_" not in info.node_namespace:
                self._names[bytes(info.endpoint_gid)[:16]] = _node_fqn(info.node_namespace, info.node_name)
        return gid in self._names

    def _in_graph(self, topic: str, gid: bytes) -> bool:
        return any(bytes(i.endpoint_gid)[:16] == gid
                   for i in self.node.get_publishers_info_by_topic(self.node.resolve_topic_name(topic)))

    def bound_publisher_present(self, topic: str) -> bool:
        """Is a publisher of the bound node on `topic` in the graph? (any publisher if unbound)"""
        infos = self.node.get_publishers_info_by_topic(self.node.resolve_topic_name(topic))
        bound = self.bound.get(topic, "")
        return any(not bound or _node_fqn(i.node_namespace, i.node_name) == bound for i in infos)

    def _reject(self, topic: str, sender: str) -> None:
        per = self.counts.setdefault(topic, {})
        per[sender] = per.get(sender, 0) + 1
        if (topic, sender) not in self._logged:
            self._logged.add((topic, sender))
            self.node.get_logger().warning(
                f"rejected {topic} from {sender}: {self.taker} {topic} from {self.bound[topic]} only "
                f"(counted in foreign_senders.{topic}; logged once per sender)")

    def summary(self) -> dict:
        """{"<topic> from <sender>": messages rejected} (the node's summary key foreign_senders)."""
        return {f"{topic} from {sender}": n for topic, per in self.counts.items() for sender, n in per.items()}

    def destroy(self) -> None:
        for tap in self.taps.values():
            tap.destroy()
