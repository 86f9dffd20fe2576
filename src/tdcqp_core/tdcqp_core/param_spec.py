"""One parameter spec for every node (ROS-free): name, type, unit, range or choices,
array size, description, whether it may change while the node runs, and which part of the
node takes it (the core's typed params object, or the node itself).

Each package's params module lists its parameters as `Field`s in one `Spec`; the
package's config/*.yaml is the only source of default values (a Field has none).  A
parameter of more than one node (the vehicle file, the frames, the NMPC's period and
latency, ...) is one Field of `GRAPH`, its default in tdcqp_core's config/graph.yaml (a `/**`
block: a params file for every node); each node's Spec takes it with `GRAPH.take(name, part)`.
From the same Field come

* the validation at start-up and at a runtime `ros2 param set` (`Field.check`: one
  message format, naming the parameter and what is allowed),
* the node's ParameterDescriptor (tdcqp_core.ros.node_util.descriptor: FloatingPointRange /
  IntegerRange so that rclpy itself refuses an out-of-range scalar, fixed types),
* what a runtime set may touch (`live`): the rest is refused with
  "read-only while running: restart the node",
* the typed params object the node's core receives (`Spec.params_class`: a frozen dataclass
  with one attribute per Field of that part) and the node's own values (`Spec.node_values`),
* the page docs/parameters.md (tdcqp_bringup.paramdoc) and the check of every config file
  against the specs (tests/integration/test_param_spec.py).

Adding a parameter is one Field in its node's Spec plus its default in the package's config
file; a live one needs nothing else (the node rebuilds what depends on it on a set).

Types: "float", "int", "bool", "str", "float[]", "str[]".  Ranges are closed [lo, hi]
unless lo_open (then (lo, hi]); None = unbounded on that side.  An array has a fixed
`size`, or at least `min_size` entries; its range applies to every entry.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, Iterable

TYPES = ("float", "int", "bool", "str", "float[]", "str[]")
#: which part of a node takes a parameter: its core's typed params object, the node itself, or (nmpc_node)
#: the reference trajectory
PARTS = ("core", "node", "trajectory")
_PY_TYPES = {"float": float, "int": int, "bool": bool, "str": str, "float[]": tuple, "str[]": tuple}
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
    part: str = "core"               # PARTS: who takes it
    attr: str = ""                   # its attribute in the typed params object ('' = the name)
    windows: bool = False            # [start, end, ...] s of sim time, given as ((start, end), ...)

    def __post_init__(self):
        assert self.type in TYPES, (self.name, self.type)
        assert self.part in PARTS, (self.name, self.part)
        assert not self.windows or self.type == "float[]", self.name

    @property
    def attribute(self) -> str:
        """The name of this parameter in the typed params object."""
        return self.attr or self.name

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

    def names(self, part: str | None = None) -> list[str]:
        """Every name, or those of one part (PARTS)."""
        return [f.name for f in self if part is None or f.part == part]

    def live_names(self) -> list[str]:
        return [f.name for f in self if f.live]

    def take(self, name: str, part: str = "node") -> Field:
        """The Field `name` as one node takes it: the same parameter, in that node's `part`."""
        return dataclasses.replace(self.fields[name], part=part)

    def params_class(self, name: str, part: str = "core", prefix: str = "") -> type:
        """A frozen dataclass with one attribute per Field of `part` (and, with `prefix`, of the
        names `prefix.NAME` only, the attribute NAME): the typed params object a core receives.
        Subclass it for methods and a docstring."""
        fields = [(f.attribute[len(prefix) + 1:] if prefix else f.attribute, _PY_TYPES[f.type]) for f in self
                  if f.part == part and (not prefix or f.name.startswith(prefix + "."))]
        return dataclasses.make_dataclass(name, fields, frozen=True)

    def build(self, cls: type, values: dict, part: str = "core"):
        """`cls` (params_class of `part`) of checked `values`."""
        return cls(**{f.attribute: values[f.name] for f in self if f.part == part})

    def node_values(self, values: dict) -> dict:
        """The node's own parameters (part node) of checked `values`, the time windows among them
        as ((start, end), ...) (tdcqp_core.time_windows)."""
        from tdcqp_core.time_windows import time_windows
        return {f.name: time_windows(f.name, values[f.name]) if f.windows else values[f.name]
                for f in self if f.part == "node"}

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


#: the parameters of more than one node: one Field each, one default (tdcqp_core config/graph.yaml), each
#: node's Spec takes those it uses (GRAPH.take); a value for all of them is set once in a `/**` block
GRAPH = Spec([
    Field("profile", "str", "defaults of the options beyond the paper (inner_node, nmpc_node: their params "
          "modules' PROFILES; docs/profiles.md): paper (Table I, Sec. III and IV exactly), robust; an option set "
          "explicitly wins", choices=("paper", "robust")),
    Field("vehicle_file", "str", "nominal vehicle description YAML ('' = tdcqp_core config/tilthex.yaml); "
          "sim_node perturbs it by the scenario's mismatch.* into the simulated vehicle"),
    Field("nmpc_period", "float", "NMPC period: nmpc_node solves every this (trigger timer: on sim time; "
          "odometry: the estimates on this grid); lockstep (sim_node, inner_node): the ticks whose time is a "
          "multiple of it wait for that tick's horizon", "s", 0.0, 10.0, lo_open=True),
    Field("horizon_latency", "float", "NMPC latency d: a horizon stamped t0 applies from the first tick at "
          "t0 + d on (0 = the next tick); sim_node's lockstep waits for it only there "
          "(tdcqp_core.lockstep.horizon_lead)", "s", 0.0, 0.5),
    Field("lockstep.horizon_gaps", "float[]", "[start, end, ...] s of sim time in which the NMPC is known to be "
          "silent (an injected stall or kill): lockstep awaits no horizon there ([] = none)", "s", windows=True),
    Field("bound.mpc_horizon", "str", "the node whose mpc/horizon and mpc/gaps this node takes (its name; "
          "relative = in this node's namespace): messages from any other publisher are rejected before they "
          "are used, counted per sender (foreign_senders) and logged once with the sender's node name; "
          "'' = from any publisher"),
    Field("frame_id.world", "str", "frame of the world: mocap/pose, ground_truth, the odometry pose, the "
          "horizon and the reference"),
    Field("frame_id.body", "str", "frame of the body: the odometry twist, rotor speeds and commands"),
    # the nodes' processes (tdcqp_core.rtclock)
    Field("cpu_affinity", "int", "pin every thread of this process to this CPU (os.sched_setaffinity; "
          "docs/realtime.md \"Pinning\"; in one process the node built last decides; -1 = off)", "", -1, 1023),
    Field("realtime.cpu_dma_latency", "int", "while the node runs, hold a PM QoS request on "
          "/dev/cpu_dma_latency: no CPU of the machine enters an idle state slower than this to "
          "leave (0 = idle CPUs poll; needs root; docs/realtime.md \"cpu_dma_latency\"; -1 = off)", "us", -1, 10**6),
    Field("realtime.sched_fifo_priority", "int", "run the node's real-time thread (sim_node realtime: the clock "
          "thread; inner_node: the ticks'; nmpc_node: the solves') and Fast DDS's shared-memory receive threads "
          "under SCHED_FIFO at this priority (1-99; needs CAP_SYS_NICE or root; tdcqp run --sched-fifo P sets P "
          "for the 1 kHz pair, P - 1 for the NMPC, so normal-priority load cannot starve the horizons; 0 = off, "
          "normal scheduling)", "", 0, 99),
])
#: the parameter every node has: its process's threads on one CPU (tdcqp_core.rtclock.set_cpu_affinity)
CPU_AFFINITY = GRAPH["cpu_affinity"]
#: the 1 kHz nodes' PM QoS request (tdcqp_core.rtclock.CpuDmaLatency): machine-wide while held
CPU_DMA_LATENCY = GRAPH["realtime.cpu_dma_latency"]


#: the defaults of GRAPH (in tdcqp_core's share directory)
GRAPH_FILE = "config/graph.yaml"


def yaml_defaults(spec: Spec, package: str, relpath: str, node: str) -> dict:
    """The default of every parameter of `spec`: those of GRAPH from tdcqp_core's config/graph.yaml,
    the rest from `package`'s `relpath` (block `node`)."""
    from tdcqp_core.config import ros_parameters, share_file
    graph = ros_parameters(share_file("tdcqp_core", GRAPH_FILE))
    own = ros_parameters(share_file(package, relpath), node)
    return {**{k: v for k, v in graph.items() if k in spec}, **own}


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

__all__ = ["CPU_AFFINITY", "CPU_DMA_LATENCY", "Field", "GRAPH", "GRAPH_FILE", "PARTS", "Spec", "TYPES",
           "READ_ONLY_REASON", "plain", "yaml_defaults"]
