"""The nodes' /diagnostics: the status each node publishes, its keys, and their parsing.

Each node publishes a diagnostic_msgs/DiagnosticArray with one DiagnosticStatus on
/diagnostics (a 1 s timer, and a last one when it stops): the status name is SIM, INNER or
NMPC, its values are the node's summary() flattened (`flat_summary`: a nested dict becomes
`outer.inner` keys) and written as text, str(value), so that `ros2 topic echo /diagnostics`
shows them as they are.  `parse_status` reads such a status back into Python values (bool,
None, int, float, text): the values of the node's own flattened summary, so a tool reads the
summary of an in-process node and a status heard on the wire alike (runner, faults, monitor).

The keys the tools read, by status (each node's summary() has them):
  SIM    state (END_STATES once the run has ended), sim_time, wall_time, ticks, crashed,
         crash_time, crash_reason, deadline_misses, sched_fifo, cpu_s, cpu_affinity,
         latency_us_p50 / latency_us_p99 (realtime only), rejected.<topic>,
         foreign_senders.<topic> from <node> (messages of a publisher it is not bound to),
         lost_reason (state lost), faults_injected.<fault>, published.<topic>
  INNER  metrics.<count> (the per-tick counts of inner_node), qp_path_* (under loop.),
         loop.<counter>, rejected.<topic>, faults_injected.<fault>, published.<topic>,
         cpu_affinity
  NMPC   faults_injected.<fault>, published.<topic>, cpu_affinity, gaps_announced
  INNER and NMPC also foreign_senders.<topic> from <node>
"""
from __future__ import annotations

import math
import re

SIM, INNER, NMPC = "hexa_sim", "tdcqp_inner", "tdcqp_nmpc"
#: the node that publishes each status
NODE_OF = {SIM: "sim_node", INNER: "inner_node", NMPC: "nmpc_node"}
#: SIM's `state` once the run has ended (hexa_sim.sim_node.EXIT_CODES)
END_STATES = ("finished", "crashed", "failed", "lost")
#: keys whose value is text, never read as a number, bool or None
TEXT_KEYS = frozenset({"state", "crash_reason", "lost_reason", "sched_fifo", "cpu_affinity", "mode"})
PUBLISHED = "published."
METRICS = "metrics."

_INT = re.compile(r"[+-]?\d+\Z")
_WORDS = {"True": True, "False": False, "None": None}


def flat_summary(summary: dict) -> dict:
    """A node's summary as diagnostic key/values: nested dicts become `outer.inner` keys."""
    flat = {}
    for key, value in summary.items():
        if isinstance(value, dict):
            flat.update({f"{key}.{k}": v for k, v in value.items()})
        else:
            flat[key] = value
    return flat


def diagnostic_array(node, stamp, name: str, level: int, message: str, summary: dict):
    """A diagnostic_msgs/DiagnosticArray with one status: `name`, and `summary` flattened,
    each value as str(value)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    arr = DiagnosticArray()
    arr.header.stamp = stamp
    st = DiagnosticStatus()
    st.level = bytes([level]) if isinstance(DiagnosticStatus().level, bytes) else level
    st.name = name
    st.message = message
    st.hardware_id = node.get_fully_qualified_name()
    st.values = [KeyValue(key=str(k), value=str(v)) for k, v in flat_summary(summary).items()]
    arr.status = [st]
    return arr


def parse_value(key: str, text: str):
    """One value as a node wrote it (str of a bool, None, int, float or text) -> that value."""
    if key in TEXT_KEYS:
        return text
    if text in _WORDS:
        return _WORDS[text]
    if _INT.match(text):
        return int(text)
    try:
        return float(text)      # also nan, inf
    except ValueError:
        return text


def parse_values(pairs) -> dict:
    """{key: Python value} from (key, text) pairs."""
    return {k: parse_value(k, v) for k, v in pairs}


def parse_status(status) -> dict:
    """{key: Python value} of a diagnostic_msgs/DiagnosticStatus."""
    return parse_values((kv.key, kv.value) for kv in status.values)


def report(summary: dict | None) -> dict:
    """An in-process node's summary as the tools read a status: flat, Python values."""
    return flat_summary(summary) if summary else {}


def section(values: dict, prefix: str) -> dict:
    """{rest of the key: value} of the keys that start with `prefix` (e.g. PUBLISHED)."""
    return {k[len(prefix):]: v for k, v in values.items() if k.startswith(prefix)}


def count(values: dict | None, key: str) -> int | None:
    """An integer count of a status (None if it has none)."""
    v = (values or {}).get(key)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        return None
    return int(v)


__all__ = ["SIM", "INNER", "NMPC", "NODE_OF", "END_STATES", "TEXT_KEYS", "PUBLISHED", "METRICS",
           "flat_summary", "diagnostic_array", "parse_value", "parse_values", "parse_status", "report",
           "section", "count"]
