"""The arguments of launch/tdcqp.launch.py and the parameters they give each node, ROS-free.

The launch file flies the graph of `tdcqp run` (docs/install-apt.md "By hand"): the same per-node
parameters (`RunConfig.overrides`: the clock, the seed, the profile, the faults; a parameter of
the graph, such as the scenario's NMPC latency, reaches every node from the scenario's `/**`
block), less what only the launcher's run monitor needs (the ~/start call).  They go in one params file of its own, after the scenario's, with a block per node
(`/**/sim_node`, ...), which the launch file removes when it shuts down.
"""
from __future__ import annotations

import os
import tempfile

import yaml

#: name -> (default, description) of every launch argument; any other is an error
ARGUMENTS = {
    "scenario": ("S1", "S1..S4, hover, figure8, or a scenario YAML"),
    "inner": ("tdcqp", "none | tdc | tdcqp | indi"),
    "clock": ("lockstep", "lockstep | realtime"),
    "seed": ("0", "the simulator's seed"),
    "duration": ("0.0", "s of sim time; 0: until Ctrl-C"),
    "namespace": ("", "the graph's namespace"),
    "vehicle_process": ("false", "true: sim_node and inner_node in one process (tdcqp_bringup vehicle)"),
    "fault": ("", "NAME@T[:DURATION], several comma-separated, as tdcqp run --fault (docs/faults-and-failsafes.md \"Faults\")"),
}
NODES = ("sim_node", "inner_node", "nmpc_node")


def check_arguments(given) -> None:
    """ValueError naming the unknown ones (a typo, an argument of another launch file)."""
    unknown = sorted(set(given) - set(ARGUMENTS))
    if unknown:
        raise ValueError(f"unknown launch argument(s) {', '.join(unknown)}; known: {', '.join(ARGUMENTS)}")


def parse_faults(text: str) -> tuple:
    """'nmpc_stall@8:0.5, mocap_dropout@12:0.5' -> ('nmpc_stall@8:0.5', 'mocap_dropout@12:0.5')."""
    return tuple(s.strip() for s in text.split(",") if s.strip())


def run_config(args: dict):
    """The RunConfig of the launch arguments `args` (ValueError on a bad one)."""
    from tdcqp_bringup.scenario import RunConfig
    check_arguments(args)
    a = {k: args.get(k, default) for k, (default, _) in ARGUMENTS.items()}
    try:
        seed, duration = int(a["seed"]), float(a["duration"])
    except ValueError as e:
        raise ValueError(f"launch argument: {e}") from None
    if a["vehicle_process"].lower() not in ("true", "false", "1", "0"):
        raise ValueError(f"vehicle_process {a['vehicle_process']!r}; allowed: true, false")
    return RunConfig(a["scenario"], inner=a["inner"], seed=seed, clock=a["clock"], duration=duration or None,
                     namespace=a["namespace"], faults=parse_faults(a["fault"])), duration


def node_parameters(args: dict) -> tuple:
    """(scenario file, {node: parameters}) of the launch arguments `args`."""
    cfg, duration = run_config(args)
    from tdcqp_bringup.faults import check_faults
    check_faults(cfg.faults, cfg.sim_duration(), in_process=False, inner=cfg.inner)
    o = cfg.overrides(min_imu_subscribers=1)
    every = o.get("/**", {}).get("ros__parameters", {})        # the run's parameters of the graph: to each node
    params = {node: {**every, **o[f"/**/{node}"]["ros__parameters"]} for node in NODES}
    params["sim_node"]["startup.wait_for_start"] = False      # no run monitor calls ~/start
    params["sim_node"]["duration"] = float(duration)          # 0: until Ctrl-C
    return cfg.scenario_file, params


def write_params_file(params: dict) -> str:
    """The nodes' parameters in a params file of their own (a block per node); the caller
    removes it."""
    fd, path = tempfile.mkstemp(prefix="tdcqp_launch_", suffix=".yaml")
    with os.fdopen(fd, "w") as f:
        yaml.safe_dump({f"/**/{node}": {"ros__parameters": p} for node, p in params.items()}, f)
    return path


#: what sim_node's exit status says (hexa_sim.sim_node.EXIT_CODES)
SIM_EXITS = {0: "the run finished", 1: "the vehicle crashed", 2: "a bad parameter", 3: "it never started",
             4: "it lost the inner loop (watchdog.command_timeout)"}


def exit_reason(node: str, returncode) -> str:
    """The launch's last word when `node`'s process has exited."""
    why = SIM_EXITS.get(returncode, "") if node in ("sim_node", "vehicle") else (
        "a bad parameter" if returncode == 2 else "")
    return (f"{node} exited with code {returncode}" + (f" ({why})" if why else "")
            + ("" if node in ("sim_node", "vehicle") and returncode in (0, 1) else
               ": the graph cannot fly without it") + "; shutting the graph down")
