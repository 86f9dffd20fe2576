"""Scenarios: ROS 2 params files with one block per node (config/scenarios/*.yaml).

A run is: the packages' default params, then the scenario file, then the run's
own overrides (inner mode, clock, seed, duration, injected faults), later ones
winning, exactly as `--ros-args --params-file A --params-file B` applies them.  A parameter
of more than one node (tdcqp_core.param_spec.GRAPH: the NMPC's latency and period, the
vehicle file, the frames, the profile) is set once for all of them, in a `/**` block of the
scenario or of the run's own file, which the launcher gives every node; each takes the ones
it declares.
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import yaml

from tdcqp_core.config import ros_parameters, share_file
from tdcqp_core.param_spec import CPU_DMA_LATENCY, GRAPH
from tdcqp_core.trajectories import trajectory_from_dict
from tdcqp_bringup.faults import Fault, node_overrides, parse_fault

INNER_MODES = ("none", "tdc", "tdcqp", "indi")
#: the inner_node / nmpc_node `profile` values (tdcqp_inner.params.PROFILES)
PROFILES = ("paper", "robust")


def split_controller(c: str) -> tuple[str, str | None]:
    """'MODE' or 'MODE:PROFILE' (a sweep's or Table II's controller, e.g. tdcqp:robust) ->
    (inner mode, profile or None); ValueError naming what is allowed."""
    mode, _, profile = str(c).partition(":")
    if mode not in INNER_MODES or (profile and profile not in PROFILES):
        raise ValueError(f"controller {c!r}; allowed: MODE or MODE:PROFILE, MODE one of {', '.join(INNER_MODES)}, "
                         f"PROFILE one of {', '.join(PROFILES)}")
    return mode, profile or None


class _NoAliasDumper(yaml.SafeDumper):
    """rcl's params-file parser refuses YAML aliases ("Will not support aliasing"): one
    list given to two nodes (the fault windows of sim_node and inner_node) is written twice."""

    def ignore_aliases(self, data):
        return True
CLOCK_MODES = ("lockstep", "realtime")
NODES = ("sim_node", "nmpc_node", "inner_node")
#: each node's params module (SPEC, yaml_defaults)
PARAMS_MODULES = {"sim_node": "hexa_sim.params", "nmpc_node": "tdcqp_nmpc.params", "inner_node": "tdcqp_inner.params"}


def params_module(node: str):
    """The params module of `node` (its SPEC and yaml_defaults)."""
    import importlib
    return importlib.import_module(PARAMS_MODULES[node])


def cpu_placement(cpus=None) -> dict:
    """`tdcqp run --pin`: each node's CPU (its cpu_affinity) and the launcher's CPUs, from
    `cpus` (default: the CPUs this process may use).  The simulator and the inner loop (the
    1 kHz pair, one after the other on every tick) share the last CPU; the NMPC, which solves
    for ~1 ms every 10 ms, gets the one before, so that its solves never delay a tick; the
    launcher and its run monitor keep every CPU but the last.  Needs at least 2 CPUs (ValueError)."""
    import os
    cpus = sorted(os.sched_getaffinity(0) if cpus is None else cpus)
    if len(cpus) < 2:
        raise ValueError(f"--pin needs at least 2 CPUs; this process may use {len(cpus)}")
    return {"sim_node": cpus[-1], "inner_node": cpus[-1], "nmpc_node": cpus[-2], "launcher": set(cpus[:-1])}


def scenario_path(name_or_path: str) -> Path:
    """S1..S4 / hover (installed scenarios) or a path to a scenario file."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") and p.exists():
        return p.resolve()
    try:
        return share_file("tdcqp_bringup", f"config/scenarios/{name_or_path}.yaml")
    except FileNotFoundError:
        raise ValueError(f"scenario {name_or_path!r}: not a file and not one of {available_scenarios()}") from None


def available_scenarios() -> list[str]:
    d = share_file("tdcqp_bringup", "config/scenarios/S1.yaml").parent
    return sorted(p.stem for p in d.glob("*.yaml"))


@dataclasses.dataclass
class RunConfig:
    scenario: str
    inner: str = "tdcqp"
    seed: int = 0
    clock: str = "lockstep"
    duration: float | None = None       # None: the trajectory's own duration
    namespace: str = ""
    faults: tuple = ()                  # Fault or 'NAME@T[:DURATION]' (tdcqp_bringup.faults)
    sched_fifo: int = 0                 # SCHED_FIFO priority of the sim's clock thread and the inner loop (0: off)
    cpu_dma_latency: int = -1           # us, the sim's and the inner loop's PM QoS request (-1: off)
    pin: bool = False                   # the 1 kHz pair on the last CPU, the NMPC on the one before (cpu_placement)
    profile: str | None = None          # inner_node's and nmpc_node's `profile` (None: the scenario's / packages')
    record_internals: bool = False      # inner/status on every tick, its nu, x2dot_0, u0, du into timeseries.npz
    placement: dict | None = dataclasses.field(default=None, repr=False, compare=False)  # cpu_placement(), if pin

    def __post_init__(self):
        self.faults = tuple(f if isinstance(f, Fault) else parse_fault(f) for f in self.faults)
        if self.inner not in INNER_MODES:
            raise ValueError(f"inner mode {self.inner!r}; allowed: {', '.join(INNER_MODES)}")
        if self.profile is not None and self.profile not in PROFILES:
            raise ValueError(f"profile {self.profile!r}; allowed: {', '.join(PROFILES)}")
        if self.clock not in CLOCK_MODES:
            raise ValueError(f"clock {self.clock!r}; allowed: {', '.join(CLOCK_MODES)}")
        if self.duration is not None and not self.duration > 0:
            raise ValueError(f"duration {self.duration}; allowed: > 0")
        if not 0 <= self.seed < 2**31:
            raise ValueError(f"seed {self.seed}; allowed: 0 .. 2^31-1")
        if not 0 <= self.sched_fifo <= 99:
            raise ValueError(f"sched_fifo {self.sched_fifo}; allowed: 0 (off) .. 99")
        if not -1 <= self.cpu_dma_latency <= CPU_DMA_LATENCY.hi:
            raise ValueError(f"cpu_dma_latency {self.cpu_dma_latency}; allowed: -1 (off) .. {CPU_DMA_LATENCY.hi} us")
        self.scenario_file = scenario_path(self.scenario)
        if self.pin and self.placement is None:
            self.placement = cpu_placement()   # once: the launcher is then pinned itself

    def base_parameters(self, node: str) -> dict:
        """Package defaults (the node's config file and graph.yaml) < scenario (its `/**` block,
        then its `/**/node` block), for `node`: the parameters of the graph only if `node`
        declares them."""
        mod = params_module(node)
        params = mod.yaml_defaults()
        params.update((k, v) for k, v in ros_parameters(self.scenario_file, node).items()
                      if k in mod.SPEC or k not in GRAPH)
        return params

    def node_parameters(self, node: str) -> dict:
        """The parameters in effect for `node` (package defaults < scenario < run)."""
        params = self.base_parameters(node)
        o, spec = self.overrides(), params_module(node).SPEC
        params.update((k, v) for k, v in o.get("/**", {}).get("ros__parameters", {}).items() if k in spec)
        params.update(o.get(f"/**/{node}", {}).get("ros__parameters", {}))
        return params

    def trajectory(self):
        """The desired trajectory the NMPC tracks (nmpc.yaml < scenario, as nmpc_node reads it).

        nmpc.yaml holds every trajectory.* name (the defaults of all motion types), so the
        merged set is read as the node reads it (names of other types ignored); the
        scenario file's own names are checked strictly against its type (a typo, or a name
        of another type, is an error)."""
        merged = self.base_parameters("nmpc_node")
        own = ros_parameters(self.scenario_file, "nmpc_node")
        trajectory_from_dict({**{k: v for k, v in own.items() if k.startswith("trajectory.")},
                              "trajectory.type": merged["trajectory.type"]})
        return trajectory_from_dict(merged, strict=False)

    def sim_duration(self) -> float:
        return float(self.duration) if self.duration else float(self.trajectory().duration)

    def overrides(self, min_imu_subscribers: int = 2) -> dict:
        """The run's own params file content (written to DIR/run_params.yaml)."""
        lock = self.clock == "lockstep"
        out = {
            "/**/sim_node": {"ros__parameters": {
                "clock_mode": self.clock, "seed": int(self.seed),
                "duration": self.sim_duration(),
                "startup.min_imu_subscribers": int(min_imu_subscribers),
                "startup.wait_for_start": True}},  # the run monitor calls sim_node/start
            "/**/nmpc_node": {"ros__parameters": {"use_sim_time": True, "trigger": "odometry" if lock else "timer"}},
            "/**/inner_node": {"ros__parameters": {
                "use_sim_time": True, "inner_mode": self.inner, "lockstep": lock,
                # the loop counts its saturated ticks where the metrics do (run_metrics.saturated_fraction)
                "metrics.window": [float(x) for x in self.trajectory().tracking_interval]}},
        }
        if self.record_internals:      # every tick's status (the run's timeseries.npz keeps its internals)
            from tdcqp_inner.params import yaml_defaults
            out["/**/inner_node"]["ros__parameters"]["status_rate"] = float(yaml_defaults()["rate"])
        if self.profile is not None:   # the options beyond the paper, in both controllers (a parameter of the graph)
            out = {"/**": {"ros__parameters": {"profile": self.profile}}, **out}
        if self.sched_fifo:   # the 1 kHz path's two threads (docs/realtime.md "SCHED_FIFO"), and one step below
            # them the NMPC's: at normal priority, load on the machine starved its horizons (late plans, a crash)
            for node in ("sim_node", "inner_node"):
                out[f"/**/{node}"]["ros__parameters"]["realtime.sched_fifo_priority"] = int(self.sched_fifo)
            out["/**/nmpc_node"]["ros__parameters"]["realtime.sched_fifo_priority"] = max(1, int(self.sched_fifo) - 1)
        if self.cpu_dma_latency >= 0:   # the same two (machine-wide, docs/realtime.md "cpu_dma_latency")
            for node in ("sim_node", "inner_node"):
                out[f"/**/{node}"]["ros__parameters"][CPU_DMA_LATENCY.name] = int(self.cpu_dma_latency)
        if self.pin:
            for node in NODES:
                out[f"/**/{node}"]["ros__parameters"]["cpu_affinity"] = self.placement[node]
        for node, params in node_overrides(self.faults, self.sim_duration()).items():
            out[f"/**/{node}"]["ros__parameters"].update(params)
        return out

    def bag_metadata(self) -> dict:
        """custom_data of a recorded bag: enough to rebuild this RunConfig (tdcqp report)."""
        return {"tdcqp.run": json.dumps({"scenario": self.scenario, "inner": self.inner, "seed": self.seed,
                                         "clock": self.clock, "duration": self.duration,
                                         "namespace": self.namespace, "sched_fifo": self.sched_fifo,
                                         "cpu_dma_latency": self.cpu_dma_latency, "pin": self.pin,
                                         "profile": self.profile, "faults": [f.spec for f in self.faults]}),
                "tdcqp.scenario_yaml": self.scenario_file.read_text()}

    def write_overrides(self, path: Path, **kw) -> Path:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "w") as f:
            f.write(f"# generated by tdcqp run: scenario {self.scenario}, inner {self.inner}, clock {self.clock}"
                    + (f", profile {self.profile}" if self.profile else "")
                    + (f", faults {' '.join(x.spec for x in self.faults)}" if self.faults else "") + "\n")
            yaml.dump(self.overrides(**kw), f, Dumper=_NoAliasDumper, sort_keys=False)
        return path
