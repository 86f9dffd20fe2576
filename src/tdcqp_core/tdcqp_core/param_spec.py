"""One parameter spec for every node (ROS-free): name, type, unit, range or choices,
array size, description, and whether it may change while the node runs.

Each package's params module lists its parameters as `Field`s in one `Spec`; the
package's config/*.yaml is the only source of default values (a Field has none).
From the same Field come

* the validation at start-up and at a runtime `ros2 param set` (`Field.check`: one
  message format, naming the parameter and what is allowed),
* the node's ParameterDescriptor (tdcqp_core.ros.node_util.descriptor: FloatingPointRange /
  IntegerRange so that rclpy itself refuses an out-of-range scalar, fixed types),
* what a runtime set may touch (`live`): the rest is refused with
  "read-only while running: restart the node".

Types: "float", "int", "bool", "str", "float[]", "str[]".  Ranges are closed [lo, hi]
unless lo_open (then (lo, hi]); None = unbounded on that side.  An array has a fixed
`size`, or at least `min_size` entries; its range applies to every entry.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, Iterable

TYPES = ("float", "int", "bool", "str", "float[]", "str[]")
READ_ONLY_REASON = "read-only while running: restart the node"


@dataclasses.dataclass(frozen=True)
class Field:
    name: str
    type: str
    description: str = ""
    unit: str = ""
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    choices: tuple = ()
    size: int | None = None          # arrays: exactly this many entries
    min_size: int = 0                # arrays: at least this many entries
    live: bool = False               # may be set while the node runs
    scalar_ok: bool = False          # arrays: one number is taken as a list of one entry

    def __post_init__(self):
        assert self.type in TYPES, (self.name, self.type)

    # --- text -------------------------------------------------------------------
    def allowed(self) -> str:
        """What is allowed, as said in messages and descriptors."""
        if self.choices:
            return ", ".join(str(c) for c in self.choices)
        if self.type == "bool":
            return "true, false"
        if self.type in ("str", "str[]"):
            return "a string" if self.type == "str" else "a list of strings"
        lo, hi = self.lo, self.hi
        if lo is None and hi is None:
            return "any finite number"
        left = "(-inf" if lo is None else f"{'(' if self.lo_open else '['}{lo}"
        right = "inf)" if hi is None else f"{hi}]"
        return f"{left}, {right}"

    def summary(self) -> str:
        """The descriptor's description: what, unit, allowed values, size, live or not."""
        parts = [self.description.rstrip(".")] if self.description else []
        if self.unit:
            parts.append(f"unit: {self.unit}")
        if self.size is not None:
            parts.append(f"{self.size} entries")
        elif self.min_size:
            parts.append(f"at least {self.min_size} entries")
        parts.append(f"allowed: {self.allowed()}")
        parts.append("live: may be set while running" if self.live else READ_ONLY_REASON)
        return "; ".join(parts)

    # --- validation -------------------------------------------------------------------
    def _fail(self, value: Any, what: str | None = None):
        raise ValueError(what or f"parameter '{self.name}' = {_plain(value)} out of range; allowed: {self.allowed()}")

    def _number(self, value: Any, integer: bool) -> float | int:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or (integer and not isinstance(value, int)):
            kind = "an integer" if integer else "a number"
            self._fail(value, f"parameter '{self.name}' must be {kind} ({self.allowed()}), got {_plain(value)}")
        x = int(value) if integer else float(value)
        if not math.isfinite(x):
            self._fail(value)
        if self.lo is not None and (x <= self.lo if self.lo_open else x < self.lo):
            self._fail(value)
        if self.hi is not None and x > self.hi:
            self._fail(value)
        return x

    def check(self, value: Any):
        """The value converted (float, int, bool, str, tuple for arrays), or ValueError."""
        t = self.type
        if t in ("float", "int"):
            x = self._number(value, t == "int")
        elif t == "bool":
            if not isinstance(value, bool):
                self._fail(value, f"parameter '{self.name}' must be true or false, got {_plain(value)}")
            x = value
        elif t == "str":
            if not isinstance(value, str):
                self._fail(value, f"parameter '{self.name}' must be a string, got {_plain(value)}")
            x = value
        else:
            if self.scalar_ok and isinstance(value, (int, float)) and not isinstance(value, bool):
                value = [value]
            if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)) and not hasattr(value, "tolist"):
                self._fail(value, f"parameter '{self.name}' must be a list, got {_plain(value)}")
            items = list(value.tolist() if hasattr(value, "tolist") else value)
            if self.size is not None and len(items) != self.size:
                self._fail(value, f"parameter '{self.name}' needs exactly {self.size} entries, got {len(items)}")
            if len(items) < self.min_size:
                self._fail(value, f"parameter '{self.name}' needs at least {self.min_size} entries, got {len(items)}")
            if t == "str[]":
                if not all(isinstance(s, str) for s in items):
                    self._fail(value, f"parameter '{self.name}' must be a list of strings, got {_plain(value)}")
                return tuple(items)
            return tuple(self._number(v, False) for v in items)
        if self.choices and x not in self.choices:
            self._fail(value, f"parameter '{self.name}' = {_plain(value)}; allowed: {self.allowed()}")
        return x


#: the parameter every node has: its process's threads on one CPU (tdcqp_core.rtclock.set_cpu_affinity)
CPU_AFFINITY = Field("cpu_affinity", "int", "pin every thread of this process to this CPU (os.sched_setaffinity; "
                     "docs/realtime.md \"Pinning\"; in one process the node built last decides; -1 = off)", "", -1, 1023)

#: the 1 kHz nodes' PM QoS request (tdcqp_core.rtclock.CpuDmaLatency): machine-wide while held
CPU_DMA_LATENCY = Field("realtime.cpu_dma_latency", "int", "while the node runs, hold a PM QoS request on "
                        "/dev/cpu_dma_latency: no CPU of the machine enters an idle state slower than this to "
                        "leave (0 = idle CPUs poll; needs root; docs/realtime.md \"cpu_dma_latency\"; -1 = off)", "us", -1, 10**6)


class Spec:
    """The parameters of one node, in order; `check` validates a flat dict."""

    def __init__(self, fields: Iterable[Field]):
        self.fields: dict[str, Field] = {}
        for f in fields:
            assert f.name not in self.fields, f.name
            self.fields[f.name] = f

    def __contains__(self, name: str) -> bool:
        return name in self.fields

    def __getitem__(self, name: str) -> Field:
        return self.fields[name]

    def __iter__(self):
        return iter(self.fields.values())

    def names(self) -> list[str]:
        return list(self.fields)

    def live_names(self) -> list[str]:
        return [f.name for f in self if f.live]

    def check(self, d: dict, ignore: Iterable[str] = ()) -> dict:
        """Every value of `d` checked and converted; unknown names are an error (they are
        almost always typos) unless listed in `ignore`."""
        ignore = set(ignore)
        unknown = sorted(k for k in d if k not in self.fields and k not in ignore)
        if unknown:
            raise ValueError(f"unknown parameter(s) {unknown}; known: {sorted(self.fields)}")
        return {k: self.fields[k].check(v) for k, v in d.items() if k in self.fields}

    def complete(self, defaults: dict, d: dict, ignore: Iterable[str] = ()) -> dict:
        """`defaults` (the package YAML) overridden by `d`, every name present, all checked."""
        missing = [n for n in self.fields if n not in defaults and n not in d]
        if missing:
            raise ValueError(f"parameter(s) {missing} have no value (not in the package's config file)")
        return self.check({**defaults, **d}, ignore)


def node_parameters(values: dict, names: Iterable[str], window_names: Iterable[str] = ()) -> dict:
    """A node's own parameters `names` out of checked `values`, the time windows among them
    (`window_names`, [start, end, ...] s) as ((start, end), ...)."""
    from tdcqp_core.time_windows import time_windows
    out = {k: values[k] for k in names}
    out.update((name, time_windows(name, values[name])) for name in window_names)
    return out


def _plain(value: Any) -> str:
    """A value as a user typed it: plain numbers (never np.float64(nan)), lists of them."""
    if hasattr(value, "tolist"):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_plain(v) for v in value) + "]"
    if isinstance(value, float):
        return repr(float(value))
    return repr(value)


plain = _plain

__all__ = ["CPU_AFFINITY", "CPU_DMA_LATENCY", "Field", "Spec", "TYPES", "READ_ONLY_REASON", "plain", "node_parameters"]
