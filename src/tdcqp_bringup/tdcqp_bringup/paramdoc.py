"""docs/parameters.md from the nodes' parameter specs: `tdcqp params --markdown`.

One table of the parameters of the graph (tdcqp_core.param_spec.GRAPH: which nodes take each),
then one table per node (sim_node, nmpc_node, inner_node), one row per parameter of its
`SPEC` (tdcqp_core.param_spec): name, type, default (the package's config/*.yaml or, for a
parameter of the graph, tdcqp_core's config/graph.yaml: the only places that hold defaults),
unit, range or choices, live or read-only, who takes it (the core's typed params object or the
node itself) and description.
A parameter whose Field has no description or unit takes them from the comment beside it in
its package's config file.
tests/integration/test_docs.py fails when docs/parameters.md differs from what this prints.
"""
from __future__ import annotations

import re

from tdcqp_core.param_spec import GRAPH, GRAPH_FILE, Field, plain

#: who takes a parameter of each part (tdcqp_core.param_spec.PARTS), per node
_TAKEN_BY = {"sim_node": {"core": "SimParams", "node": "node"},
             "nmpc_node": {"core": "NmpcParams", "node": "node", "trajectory": "trajectory"},
             "inner_node": {"core": "InnerParams", "node": "node"}}
#: (node, package, its params module's import path, config file, what it is)
NODES = (
    ("sim_node", "hexa_sim", "hexa_sim.params", "config/sim.yaml",
     "the MuJoCo simulator; every parameter is read-only while it runs (the physics is set up once)"),
    ("nmpc_node", "tdcqp_nmpc", "tdcqp_nmpc.params", "config/nmpc.yaml", "the NMPC outer loop"),
    ("inner_node", "tdcqp_inner", "tdcqp_inner.params", "config/inner.yaml", "the inner loop"),
)

_COMMENT = re.compile(r"^\s+([A-Za-z0-9_.]+):[^#]*#\s*(.*?)\s*$")
_UNITS = {"s", "Hz", "m", "m/s", "m/s^2", "rad/s", "rad/s^2", "rad", "deg", "kg", "us", "N m", "N s/m",
          "m/s^2/sqrt(s)", "rad/s/sqrt(s)", "N s/(m rad/s)", "s wall", "Hz of /clock"}


def _yaml_comments(package: str, relpath: str) -> dict[str, str]:
    """name -> the comment beside it in the package's params file."""
    from tdcqp_core.config import share_file
    out = {}
    for line in share_file(package, relpath).read_text().splitlines():
        m = _COMMENT.match(line)
        if m:
            out[m.group(1)] = m.group(2)
    return out


def _split_unit(comment: str) -> tuple[str, str]:
    """'m/s^2 per sample (white)' -> ('m/s^2', 'per sample (white)'); no unit -> ('', comment)."""
    for unit in sorted(_UNITS, key=len, reverse=True):
        if comment == unit or comment.startswith((unit + " ", unit + ",", unit + ";")):
            rest = comment[len(unit):].lstrip(" ,;")
            return unit, rest
    return "", comment


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _default(value) -> str:
    if isinstance(value, str):
        return f'`"{value}"`' if value == "" else f"`{value}`"
    if isinstance(value, bool):
        return f"`{str(value).lower()}`"
    return f"`{plain(value)}`"


def _range(f: Field) -> str:
    if f.type in ("str", "str[]") and not f.choices:
        return ""
    if f.type == "bool":
        return ""
    allowed = f.allowed()
    if f.size is not None:
        allowed += f"; {f.size} entries"
    elif f.min_size:
        allowed += f"; at least {f.min_size} entries"
    return allowed


def node_rows(module_name: str, package: str, config: str) -> list[tuple]:
    import importlib
    mod = importlib.import_module(module_name)
    defaults = mod.yaml_defaults()
    comments = _yaml_comments(package, config)
    rows = []
    node = next(n for n, _p, m, _c, _w in NODES if m == module_name)
    for f in mod.SPEC:
        description, unit = f.description, f.unit
        if not description:
            unit_c, description = _split_unit(comments.get(f.name, ""))
            unit = unit or unit_c
        where = "graph, " if f.name in GRAPH else ""
        rows.append((f.name, f.type, _default(defaults[f.name]) if f.name in defaults else "",
                     unit, _range(f), f"{'live' if f.live else 'read-only'}; {where}{_TAKEN_BY[node][f.part]}",
                     description))
    return rows


def graph_rows() -> list[tuple]:
    """(name, type, default, unit, range, the nodes that take it, description) of GRAPH."""
    import importlib
    from tdcqp_core.config import ros_parameters, share_file
    defaults = ros_parameters(share_file("tdcqp_core", GRAPH_FILE))
    specs = {node: importlib.import_module(module).SPEC for node, _p, module, _c, _w in NODES}
    return [(f.name, f.type, _default(defaults[f.name]), f.unit, _range(f),
             ", ".join(n for n, spec in specs.items() if f.name in spec), f.description) for f in GRAPH]


def markdown() -> str:
    lines = [
        "# Parameters",
        "",
        "Every parameter of the three nodes, generated from their parameter specs",
        "(`hexa_sim.params.SPEC`, `tdcqp_nmpc.params.SPEC`, `tdcqp_inner.params.SPEC`, built from",
        "`tdcqp_core.param_spec.Field`) by `tdcqp params --markdown > docs/parameters.md`; do not edit",
        "by hand (tests/integration/test_docs.py fails when this page differs from what the command prints).",
        "",
        "Defaults are the packages' config files (the only place that holds them; a parameter of more",
        f"than one node, *graph*, has its default in `src/tdcqp_core/{GRAPH_FILE}`); a scenario file",
        "(`src/tdcqp_bringup/config/scenarios/*.yaml`) overrides some, a parameter of the graph in its",
        "`/**` block, which reaches every node. *live* parameters may be set",
        "while the node runs (`ros2 param set`, validated by the same rules and applied at the next tick",
        "or solve); every other one is refused then: \"read-only while running: restart the node\".",
        "`ros2 param describe` prints the same type, unit, range and live flag. Ranges are closed",
        "`[lo, hi]` unless written `(lo, hi]`; a list's range applies to every entry. Time windows",
        "(`fault.*`, `lockstep.horizon_gaps`) are `[start, end, ...]` in s of sim time.",
        "See [faults-and-failsafes.md](faults-and-failsafes.md#live-parameters) for the rules.",
    ]
    lines += ["", "## The graph", "",
              f"The parameters of more than one node: one spec entry each (`tdcqp_core.param_spec.GRAPH`), "
              f"one default (`src/tdcqp_core/{GRAPH_FILE}`); each node below lists those it takes.", "",
              "| name | type | default | unit | range / choices | nodes | description |",
              "|---|---|---|---|---|---|---|"]
    for row in graph_rows():
        lines.append("| " + " | ".join(_cell(c) for c in (f"`{row[0]}`",) + row[1:]) + " |")
    for node, package, module, config, what in NODES:
        rows = node_rows(module, package, config)
        lines += ["", f"## {node}", "",
                  f"`ros2 run {package} {node}`: {what}. Defaults: `src/{package}/{config}` (*graph*: "
                  f"`src/tdcqp_core/{GRAPH_FILE}`). *set*: live or read-only while the node runs; who takes "
                  f"it: the core's typed params object or the node itself.", "",
                  "| name | type | default | unit | range / choices | set | description |",
                  "|---|---|---|---|---|---|---|"]
        for name, type_, default, unit, rng, live, description in rows:
            lines.append("| " + " | ".join(_cell(c) for c in (f"`{name}`", type_, default, unit, rng, live,
                                                              description)) + " |")
    return "\n".join(lines) + "\n"


def cmd_params(args) -> int:
    if args.markdown:
        print(markdown(), end="")
        return 0
    for node, package, module, config, _what in NODES:
        for name, type_, default, unit, rng, live, _d in node_rows(module, package, config):
            print(f"{node} {name} {type_} {default.strip('`')} {unit} {rng} {live}".rstrip())
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser("params", help="every node's parameters with type, default, unit, range, live or not "
                                      "(--markdown: docs/parameters.md)")
    p.add_argument("--markdown", action="store_true", help="the page docs/parameters.md")
    p.set_defaults(func=cmd_params)


__all__ = ["markdown", "node_rows", "graph_rows", "add_parser", "cmd_params", "NODES"]
