"""Small helpers shared by the nodes (rclpy): parameters from a dict of
defaults with descriptors, throttled rejection counters, diagnostics.

Imported by nodes only; algorithms never import rclpy.
"""
from __future__ import annotations

import time

from rcl_interfaces.msg import ParameterDescriptor

#: history depth of the graph's reliable high-rate writers: a KEEP_LAST writer overwrites
#: samples a slow reader (the recorder on a loaded machine) has not acknowledged yet, so keep
#: 1 s of 1 kHz samples (depth 10 lost 700 of 8000 commands, S4 with both cores busy)
WRITER_DEPTH = 1000


def declare_parameters_from_defaults(node, defaults: dict, descriptions: dict | None = None) -> dict:
    """Declare one ROS parameter per (flat) key of `defaults`; return the values in
    effect (defaults overridden by params files / command line).

    Types are dynamic (an int where a float is expected is fine): the core's
    `*_params_from_dict` validates every value with a message naming it.  An
    empty-list default is declared as a double array.
    """
    from rclpy.parameter import Parameter
    descriptions = descriptions or {}
    values = {}
    for name, default in defaults.items():
        desc = ParameterDescriptor(description=descriptions.get(name, ""), dynamic_typing=True)
        if isinstance(default, (list, tuple)) and len(default) == 0:
            desc.dynamic_typing = False  # a typed declaration may not be dynamic
            param = node.declare_parameter(name, Parameter.Type.DOUBLE_ARRAY, desc)
            values[name] = list(param.value) if param.type_ != Parameter.Type.NOT_SET else []
            continue
        if isinstance(default, tuple):
            default = list(default)
        param = node.declare_parameter(name, default, desc)
        v = param.value
        values[name] = list(v) if hasattr(v, "__len__") and not isinstance(v, str) else v
    return values


def reject_unknown_overrides(node, declared: dict) -> None:
    """Raise ValueError if the user set parameters this node does not know."""
    overrides = node._parameter_overrides if hasattr(node, "_parameter_overrides") else {}
    unknown = sorted(k for k in overrides if k not in declared and k != "use_sim_time")
    if unknown:
        raise ValueError(f"{node.get_name()}: unknown parameter(s) {unknown}; known: {sorted(declared)}")


class RejectCounter:
    """Counts rejected inputs by reason and logs at most once per `period` s per reason."""

    def __init__(self, logger, period: float = 1.0):
        self.logger = logger
        self.period = period
        self.counts: dict[str, int] = {}
        self._last: dict[str, float] = {}

    def reject(self, reason: str, detail: str) -> None:
        self.counts[reason] = self.counts.get(reason, 0) + 1
        now = time.monotonic()
        if now - self._last.get(reason, -1e9) >= self.period:
            self._last[reason] = now
            self.logger.warning(f"rejected {reason} (#{self.counts[reason]}): {detail}")

    @property
    def total(self) -> int:
        return sum(self.counts.values())


def diagnostic_array(node, stamp, name: str, level: int, message: str, values: dict):
    """A diagnostic_msgs/DiagnosticArray with one status."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    arr = DiagnosticArray()
    arr.header.stamp = stamp
    st = DiagnosticStatus()
    st.level = bytes([level]) if isinstance(DiagnosticStatus().level, bytes) else level
    st.name = name
    st.message = message
    st.hardware_id = node.get_fully_qualified_name()
    st.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
    arr.status = [st]
    return arr


def make_executor(kind: str | None = None, context=None):
    """The executor for tdcqp's nodes: 'events' (rclpy.experimental.EventsExecutor),
    'single' (SingleThreadedExecutor) or 'multi' (MultiThreadedExecutor, for comparison);
    default from $TDCQP_EXECUTOR, else events.
    See README "Executors" for the measurement behind the default."""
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
    """Spin one node until its context shuts down or `until()` is true.

    spin_once in a loop, not spin(): rclpy 7.1's EventsExecutor.spin() was seen
    here to busy-wait at 100 % of a core and to ignore SIGINT/SIGTERM.
    """
    executor = executor or make_executor(context=node.context)
    executor.add_node(node)
    try:
        while node.context.ok() and not until():
            executor.spin_once(timeout_sec=0.1)
    finally:
        executor.remove_node(node)
        executor.shutdown()


def flat_summary(summary: dict) -> dict:
    """A node's summary as diagnostic key/values: nested dicts become `outer.inner` keys."""
    flat = {}
    for key, value in summary.items():
        if isinstance(value, dict):
            flat.update({f"{key}.{k}": v for k, v in value.items()})
        else:
            flat[key] = value
    return flat


def run_node(node_class, name: str, args=None) -> int:
    """The `main` of a tdcqp node: init, build, spin until SIGINT/SIGTERM, clean shutdown.

    SIGINT/SIGTERM end the spin (our handler, not rclpy's, so that the context is still
    up): the node then publishes its final /diagnostics (its published-message counts, so
    a recorder can prove it lost nothing) before it is destroyed.  A bad parameter
    (ValueError from the node's validation) is printed with the node's name and exits 2;
    a clean stop exits 0.  A node with an `exit_code` property ends the spin by itself when
    that is no longer None (sim_node: its run finished, crashed or failed) and the process
    exits with it, its `final_log_line()` (if any) the last line it logs.
    """
    import signal
    import sys

    import rclpy
    from rclpy.signals import SignalHandlerOptions
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, frame: stop.append(signum))
    code, node = 0, None
    try:
        node = node_class()
        ended = lambda: getattr(node, "exit_code", None) is not None  # noqa: E731
        spin_node(node, until=lambda: bool(stop) or ended())
        if hasattr(node, "publish_diagnostics"):
            from rclpy.duration import Duration
            node.publish_diagnostics()
            for pub in node.publishers:   # every message sent (the last tick's too) reaches its readers
                pub.wait_for_all_acked(Duration(seconds=1.0))
        if ended():
            code = node.exit_code
        if hasattr(node, "final_log_line"):
            node.get_logger().info(node.final_log_line())
    except ValueError as e:
        print(f"{name}: {e}", file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return code
