"""The scenario files are composed from their parts (tdcqp_bringup.scenario_parts): each shared
fact in one part file, the committed scenarios what the parts compose to."""
from pathlib import Path

import yaml

from tdcqp_bringup import scenario_parts

SCENARIOS_DIR = Path(__file__).resolve().parents[3] / "src" / "tdcqp_bringup" / "config" / "scenarios"


def test_every_committed_scenario_is_what_its_parts_compose_to():
    for name in scenario_parts.SCENARIOS:
        composed = scenario_parts.compose(name, SCENARIOS_DIR / "parts")
        assert (SCENARIOS_DIR / f"{name}.yaml").read_text() == composed, \
            f"{name}.yaml is stale: python -m tdcqp_bringup.scenario_parts src/tdcqp_bringup/config/scenarios"


def test_a_shared_value_lives_in_one_part_only():
    seen = {}
    for part in sorted((SCENARIOS_DIR / "parts").glob("*.yaml")):
        _, _, blocks = scenario_parts.parse_part(part.read_text())
        for node, lines in blocks.items():
            for key, _ in lines:
                if key is not None and part.stem not in scenario_parts.SCENARIOS:
                    assert (node, key) not in seen, f"{node} {key} in {seen.get((node, key))} and {part.name}"
                    seen[(node, key)] = part.name


def test_a_later_part_replaces_a_key_in_place_and_a_change_of_a_part_reaches_every_scenario(tmp_path):
    (tmp_path / "base.yaml").write_text("# base\n/**/nmpc_node:\n  ros__parameters:\n"
                                        "    trajectory.peak_frequency: 0.40\n    trajectory.height: 1.0\n")
    (tmp_path / "A.yaml").write_text("# A\n# parts: base\n/**/nmpc_node:\n  ros__parameters:\n"
                                     "    trajectory.peak_frequency: 0.52    # its own\n")
    (tmp_path / "B.yaml").write_text("# B\n# parts: base\n")
    a = yaml.safe_load(scenario_parts.compose("A", tmp_path))["/**/nmpc_node"]["ros__parameters"]
    assert list(a.items()) == [("trajectory.peak_frequency", 0.52), ("trajectory.height", 1.0)]
    (tmp_path / "base.yaml").write_text((tmp_path / "base.yaml").read_text().replace("1.0", "1.5"))
    for name in ("A", "B"):
        p = yaml.safe_load(scenario_parts.compose(name, tmp_path))["/**/nmpc_node"]["ros__parameters"]
        assert p["trajectory.height"] == 1.5


def test_the_check_mode_finds_a_stale_file(tmp_path):
    import shutil
    shutil.copytree(SCENARIOS_DIR, tmp_path / "scenarios")
    assert scenario_parts.main([str(tmp_path / "scenarios"), "--check"]) == 0
    s1 = tmp_path / "scenarios" / "S1.yaml"
    s1.write_text(s1.read_text().replace("0.40", "0.41"))
    assert scenario_parts.main([str(tmp_path / "scenarios"), "--check"]) == 1
