"""The scenario files composed from their parts: one place for each fact of a scenario.

    tools/run python -m tdcqp_bringup.scenario_parts src/tdcqp_bringup/config/scenarios [--check]

config/scenarios/parts/ holds what the scenarios share (realism.yaml: the sensors', ESCs' and
rotors' realism and the NMPC's latency; minimal_mismatch.yaml: the real robot's minimal
mismatch; chirp.yaml: the paper's chirp (19)) and, per scenario, only what is its own
(parts/S1.yaml ... hover.yaml: its description, a line `# parts: NAME ...` naming the shared
parts it stands on, in order, and its own node blocks).  A `/**` block holds the parameters
of the graph (tdcqp_core.param_spec.GRAPH, e.g. the NMPC's latency): every node takes them.  Each config/scenarios/NAME.yaml is
composed from them: one self-contained ROS 2 params file, as `ros2 run ... --params-file` and
`tdcqp run --scenario` take it.  A key set by a later part replaces the earlier one (its line
stays where the key first stood).  src/tdcqp_bringup/test/test_scenarios.py fails while a
composed file is stale.
"""
from __future__ import annotations

import re
import sys
from pathlib import Path

#: the composed scenarios (config/scenarios/NAME.yaml from parts/NAME.yaml)
SCENARIOS = ("S1", "S2", "S3", "S4", "hover", "figure8")
#: the blocks, in the order the composed files list them: every node's (GRAPH), then each node's
NODES = ("/**", "sim_node", "nmpc_node", "inner_node")
_BLOCK = re.compile(r"^/\*\*(?:/(\w+))?:\s*$")
_KEY = re.compile(r"^    ([\w.]+):")


def parse_part(text: str) -> tuple[list[str], list[str], dict]:
    """(comment lines before the first block, the shared parts it names, {node: [(key, line)]})."""
    comments, parts, blocks, node = [], [], {}, None
    for line in text.splitlines():
        m = _BLOCK.match(line)
        if m:
            node = m.group(1) or "/**"
            blocks.setdefault(node, [])
            continue
        if node is None:
            if line.startswith("# parts:"):
                parts = line.split(":", 1)[1].split()
            elif line.startswith("#"):
                comments.append(line)
            elif line.strip():
                raise ValueError(f"a part holds comments and /**/NODE blocks only: {line!r}")
            continue
        if line.strip() in ("", "ros__parameters:"):
            continue
        k = _KEY.match(line)
        blocks[node].append((k.group(1) if k else None, line))   # None: a comment line inside the block
    return comments, parts, blocks


def compose(name: str, parts_dir: Path) -> str:
    """config/scenarios/NAME.yaml's text from parts/NAME.yaml and the parts it names."""
    own_comments, shared, own = parse_part((parts_dir / f"{name}.yaml").read_text())
    head = own_comments + ["#",
                           f"# A ROS 2 params file: `ros2 run hexa_sim sim_node --ros-args --params-file {name}.yaml`",
                           f"# (and likewise for nmpc_node) starts the scenario by hand; `tdcqp run --scenario {name}`",
                           "# starts the whole graph with it.  Keys /**/NODE match the node in any namespace.",
                           f"# Composed from parts/{name}.yaml and parts/{{{','.join(shared)}}}.yaml by",
                           "# `python -m tdcqp_bringup.scenario_parts`: edit the parts, not this file."]
    merged: dict[str, list] = {}
    for part in shared + [None]:
        comments, _, blocks = parse_part((parts_dir / f"{part}.yaml").read_text()) if part else ([], [], own)
        if comments:
            head += ["#"] + comments
        for node, lines in blocks.items():
            out = merged.setdefault(node, [])
            for key, line in lines:
                at = next((i for i, (k, _) in enumerate(out) if key is not None and k == key), None)
                if at is None:
                    out.append((key, line))
                else:
                    out[at] = (key, line)
    body = []
    for node in [n for n in NODES if n in merged] + [n for n in merged if n not in NODES]:
        body += [f"{node}:" if node == "/**" else f"/**/{node}:", "  ros__parameters:"] + [line for _, line in merged[node]]
    return "\n".join(head + body) + "\n"


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0].startswith("-"):
        print(__doc__.split("\n\n")[1], file=sys.stderr)
        return 2
    out_dir, check = Path(argv[0]), "--check" in argv[1:]
    stale = []
    for name in SCENARIOS:
        text, path = compose(name, out_dir / "parts"), out_dir / f"{name}.yaml"
        if path.exists() and path.read_text() == text:
            continue
        stale.append(path)
        if not check:
            path.write_text(text)
    print(("stale: " if check else "written: ") + (", ".join(map(str, stale)) or "none"))
    return 1 if check and stale else 0


if __name__ == "__main__":
    sys.exit(main())
