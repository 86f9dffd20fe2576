"""The parameter specs against every config file, and what the specs make (ROS-free but the last).

One Field per parameter (tdcqp_core.param_spec): every key of every package config file and
scenario part is a Field of its node, every Field has exactly one default, a parameter of more
than one node is one Field of GRAPH with its default in tdcqp_core's config/graph.yaml only,
no scenario part repeats a value another part of its scenario sets, and the typed params
objects, the node parameter names and the live reconfiguration of the inner loop come from the
specs.
"""
from __future__ import annotations

import dataclasses
import importlib
from pathlib import Path

import numpy as np
import pytest
import yaml

from tdcqp_core.param_spec import GRAPH, GRAPH_FILE, Field, Spec

SRC = Path(__file__).resolve().parents[2] / "src"
#: node -> (its package, its config file, its params module)
NODES = {"sim_node": ("hexa_sim", "config/sim.yaml", "hexa_sim.params"),
         "nmpc_node": ("tdcqp_nmpc", "config/nmpc.yaml", "tdcqp_nmpc.params"),
         "inner_node": ("tdcqp_inner", "config/inner.yaml", "tdcqp_inner.params")}
PARTS_DIR = SRC / "tdcqp_bringup" / "config" / "scenarios" / "parts"


def _spec(node: str) -> Spec:
    return importlib.import_module(NODES[node][2]).SPEC


def _blocks(path: Path) -> dict:
    """{block key: its ros__parameters} of a params file (a part may hold none)."""
    data = yaml.safe_load(path.read_text()) or {}
    return {k: (v or {}).get("ros__parameters", {}) for k, v in data.items()}


def _defaults_files() -> dict:
    """{file: {node or '/**': its parameters}} of every file that holds defaults."""
    out = {SRC / "tdcqp_core" / GRAPH_FILE: _blocks(SRC / "tdcqp_core" / GRAPH_FILE)}
    for node, (package, config, _m) in NODES.items():
        path = SRC / package / config
        out[path] = _blocks(path)
    return out


def test_every_key_of_every_config_file_is_a_field_of_its_node():
    for path, blocks in _defaults_files().items():
        for block, params in blocks.items():
            spec = GRAPH if block == "/**" else _spec(block)
            unknown = sorted(set(params) - set(spec.names()))
            assert not unknown, (path, block, unknown)
    graph = _blocks(SRC / "tdcqp_core" / GRAPH_FILE)
    assert list(graph) == ["/**"], "graph.yaml holds one /** block: a params file for every node"
    for path in sorted(PARTS_DIR.glob("*.yaml")):
        for block, params in _blocks(path).items():
            spec = GRAPH if block == "/**" else _spec(block.split("/")[-1])
            unknown = sorted(set(params) - set(spec.names()))
            assert not unknown, (path.name, block, unknown)


def test_every_field_has_exactly_one_default_and_no_default_is_in_two_files():
    files = _defaults_files()
    holders: dict[str, list] = {}
    for path, blocks in files.items():
        for params in blocks.values():
            for name in params:
                holders.setdefault(name, []).append(path.relative_to(SRC))
    copied = {name: where for name, where in holders.items() if len(where) > 1}
    assert not copied, f"a default in more than one file: {copied}"
    graph = files[SRC / "tdcqp_core" / GRAPH_FILE]["/**"]
    for node, (package, config, _m) in NODES.items():
        own = files[SRC / package / config][node]
        for f in _spec(node):
            where = [w for w, params in (("graph.yaml", graph if f.name in GRAPH else {}), (config, own))
                     if f.name in params]
            assert len(where) == 1, (node, f.name, where)
            f.check(graph[f.name] if f.name in GRAPH else own[f.name])   # the default is allowed by its Field
    assert set(graph) == set(GRAPH.names()), "graph.yaml holds the default of every Field of GRAPH"


def test_a_parameter_of_two_nodes_is_one_field_of_the_graph():
    specs = {node: _spec(node) for node in NODES}
    for node, spec in specs.items():
        for f in spec:
            if f.name in GRAPH:   # taken as it is, only its part is the node's
                assert dataclasses.replace(f, part=GRAPH[f.name].part) == GRAPH[f.name], (node, f.name)
            others = [n for n, s in specs.items() if n != node and f.name in s]
            assert f.name in GRAPH or not others, f"{f.name} of {node} and {others}: make it a Field of GRAPH"
    for f in GRAPH:
        assert sum(f.name in s for s in specs.values()) >= 2, f"{f.name}: a Field of GRAPH that fewer than two nodes take"


def _scenario_parts() -> dict:
    """{scenario: [part names, in order, its own last]} (tdcqp_bringup.scenario_parts)."""
    from tdcqp_bringup.scenario_parts import SCENARIOS, parse_part
    return {name: parse_part((PARTS_DIR / f"{name}.yaml").read_text())[1] + [name] for name in SCENARIOS}


def test_no_scenario_part_repeats_a_value_of_another_part_and_the_graph_is_set_once():
    for scenario, parts in _scenario_parts().items():
        seen: dict = {}
        for part in parts:
            for block, params in _blocks(PARTS_DIR / f"{part}.yaml").items():
                for name, value in params.items():
                    if name in GRAPH:
                        assert block == "/**", (part, block, name, "a parameter of the graph: set it in /**")
                    key = (block, name)
                    assert seen.get(key, (None, object()))[1] != value, (
                        scenario, part, name, f"the same value as part {seen[key][0]}")
                    seen[key] = (part, value)


def test_the_horizon_latency_of_a_scenario_reaches_the_simulator_and_the_inner_loop_alike():
    from tdcqp_bringup.scenario import RunConfig
    cfg = RunConfig("S1")
    sim, inner = cfg.base_parameters("sim_node"), cfg.base_parameters("inner_node")
    assert sim["horizon_latency"] == inner["horizon_latency"] == 0.003
    assert "horizon_latency" not in cfg.base_parameters("nmpc_node")       # the NMPC does not declare it
    assert sim["nmpc_period"] == inner["nmpc_period"] == cfg.base_parameters("nmpc_node")["nmpc_period"]


def test_node_names_and_the_typed_params_objects_come_from_the_specs():
    from hexa_sim import params as sim
    from tdcqp_inner import params as inner
    from tdcqp_nmpc import params as nmpc
    for mod, cls, params in ((inner, inner.InnerParams, inner.default_inner_params()),
                             (nmpc, nmpc.NmpcParams, nmpc.default_nmpc_params())):
        assert mod.NODE_NAMES == tuple(f.name for f in mod.SPEC if f.part == "node")
        assert [x.name for x in dataclasses.fields(cls)] == [f.attribute for f in mod.SPEC if f.part == "core"]
        assert dataclasses.replace(params) == params
    assert sim.NODE_NAMES == tuple(f.name for f in sim.SPEC if f.part == "node")
    p = sim.default_sim_params()
    for f in sim.SPEC:
        group, _, field = f.name.partition(".")
        if f.part == "core" and field and group not in ("mismatch", "payload"):
            assert hasattr(getattr(p, group), field), f.name
    # a time window is given to the node as ((start, end), ...)
    assert inner.node_values({"fault.qp_fail": [1.0, 2.0]})["fault.qp_fail"] == ((1.0, 2.0),)
    assert nmpc.FAULT_WINDOWS == ("fault.stall", "fault.horizon_nan", "fault.horizon_bad_size")


def test_a_field_added_is_one_entry_everywhere():
    """A float with a range added to a Spec: validated, in the typed object, described, documented."""
    spec = Spec([Field("gain", "float", "a gain", "1/s", 0.0, 10.0, live=True),
                 Field("period", "float", "a period", "s", 0.0, 1.0, lo_open=True, part="node")])
    cls = spec.params_class("Params")
    values = spec.check({"gain": 2, "period": 0.5})
    assert spec.build(cls, values) == cls(gain=2.0) and spec.node_values(values) == {"period": 0.5}
    with pytest.raises(ValueError, match=r"'gain' = 11.0 out of range; allowed: \[0.0, 10.0\]"):
        spec.check({"gain": 11.0})
    with pytest.raises(ValueError, match=r"allowed: \(0.0, 1.0\]"):
        spec.check({"period": 0.0})
    assert "unit: 1/s" in spec["gain"].summary() and "live" in spec["gain"].summary()


def _other_value(f: Field, value):
    """A valid value of `f` other than `value`."""
    if f.choices:
        return next(c for c in f.choices if c != value)
    if f.type == "bool":
        return not value
    if f.type == "float[]":
        return tuple(min(v * 1.25 if v else 1.0, f.hi or np.inf) for v in value)
    return min(value * 1.25 if value else 0.01, f.hi or np.inf)


def _value_attributes(loop) -> dict:
    """The attributes of `loop` that compare by value (numbers, arrays, tuples, dataclasses)."""
    out = {}
    for name, v in vars(loop).items():
        if isinstance(v, (int, float, str, bool, tuple, np.ndarray)) or dataclasses.is_dataclass(v):
            out[name] = v
    return out


def _equal(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(np.asarray(a), np.asarray(b))
    return a == b


#: the loop's last input carries over a live set (bumpless), whatever the new bounds
CARRIED = ("_u_prev", "_last_good_cmd")


@pytest.mark.parametrize("name", [f.name for f in importlib.import_module("tdcqp_inner.params").SPEC
                                  if f.live and f.part == "core"])
def test_a_live_set_of_each_live_field_makes_the_loop_a_fresh_loop_of_the_new_parameters(name):
    """No list of names: every attribute a live parameter decides is what a loop built for the
    new parameters has; the state carries on."""
    from tdcqp_core.vehicle import load_vehicle
    from tdcqp_inner.inner_loop import InnerLoop
    from tdcqp_inner.params import SPEC, default_inner_params, inner_params_from_dict, inner_params_to_dict
    vehicle = load_vehicle(None)
    p1 = default_inner_params()
    changes = {name: _other_value(SPEC[name], getattr(p1, name))}
    if name in ("use_vehicle_u_bounds", "u_min", "u_max"):   # the parameters' bounds, inside the vehicle's
        changes = {"use_vehicle_u_bounds": False, "u_min": 1.5 * vehicle.u_min, "u_max": 0.9 * vehicle.u_max}
    p2 = inner_params_from_dict({**inner_params_to_dict(p1), **changes})
    loop, fresh = InnerLoop(vehicle, p1), InnerLoop(vehicle, p2)
    before = _value_attributes(loop)
    loop.apply_params(p2)
    after, want = _value_attributes(loop), _value_attributes(fresh)
    changed = [k for k in want if not _equal(want[k], before.get(k))]
    assert changed or name in ("horizon_timeout", "mocap_timeout"), (name, "changes nothing")
    for k in want:
        if k in CARRIED:
            assert _equal(after[k], before[k]), (name, k, "the state must carry on")
        else:
            assert _equal(after[k], want[k]), (name, k, "not applied by a live set")


def test_the_descriptor_shows_unit_and_range():
    node_util = pytest.importorskip("tdcqp_core.ros.node_util", reason="needs rclpy (ROS 2)")
    from tdcqp_inner.params import SPEC
    d = node_util.descriptor(SPEC["horizon_max_lead"])
    assert "unit: s" in d.description and "allowed: [0.0, 1000.0]" in d.description
    assert (d.floating_point_range[0].from_value, d.floating_point_range[0].to_value) == (0.0, 1000.0)
    d = node_util.descriptor(SPEC["k_p"])                                  # a list: each entry's range
    assert (d.floating_point_range[0].from_value, d.floating_point_range[0].to_value) == (0.0, 1e4)
    d = node_util.descriptor(GRAPH["cpu_affinity"])
    assert (d.integer_range[0].from_value, d.integer_range[0].to_value) == (-1, 1023)


def test_the_scenarios_graph_block_reaches_every_node_and_describe_shows_unit_and_range():
    """rcl applies a scenario's `/**` block to every node: sim_node and inner_node take its
    horizon_latency, nmpc_node (which does not declare it) starts all the same."""
    pytest.importorskip("rclpy", reason="needs rclpy (ROS 2)")
    import rclpy
    from rclpy.context import Context
    from domains import domain
    from hexa_sim.sim_node import SimNode
    from tdcqp_bringup.scenario import scenario_path
    from tdcqp_inner.inner_node import InnerNode
    from tdcqp_nmpc.nmpc_node import NmpcNode
    context = Context()
    rclpy.init(args=["--ros-args", "--params-file", str(scenario_path("S1"))], context=context,
               domain_id=int(domain(3)))
    try:
        sim, inner = SimNode(context=context), InnerNode(context=context)
        nmpc = NmpcNode(context=context, parameter_overrides=[])
        for node in (sim, inner):
            assert node.get_parameter("horizon_latency").value == 0.003, node.get_name()
        assert not nmpc.has_parameter("horizon_latency")
        assert nmpc.get_parameter("nmpc_period").value == inner.get_parameter("nmpc_period").value == 0.01
        d = inner.describe_parameters(["horizon_latency"])[0]
        assert "unit: s" in d.description and "allowed: [0.0, 0.5]" in d.description
        assert (d.floating_point_range[0].from_value, d.floating_point_range[0].to_value) == (0.0, 0.5)
        for node in (sim, inner, nmpc):
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
