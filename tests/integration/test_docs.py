"""The documentation against the tree: the generated parameter page is current, every
reference to a README or docs/ section resolves to a file and a heading that exist, and
the tree speaks of the project only (no development history in docs, code or tests)."""
from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("tdcqp_msgs", "tdcqp_core", "hexa_sim", "tdcqp_nmpc", "tdcqp_inner", "tdcqp_bringup", "tdcqp_bench")
#: directories never searched: version control, virtual environments, colcon's outputs, run outputs
_SKIP_DIRS = {".git", ".venv", "venv", "node_modules", "__pycache__", ".pytest_cache", "out"}
_SKIP_PATHS = {ROOT / "ros_ws" / d for d in ("build", "install", "log", "src")}


def tree_files(*suffixes: str) -> list[Path]:
    """The project's files ending in one of `suffixes` (no symlinked directories followed)."""
    out = []
    for dirpath, dirnames, filenames in os.walk(ROOT):
        here = Path(dirpath)
        dirnames[:] = sorted(d for d in dirnames
                             if d not in _SKIP_DIRS and not d.startswith("venv") and here / d not in _SKIP_PATHS
                             and not (here / d).is_symlink())
        out += [here / f for f in sorted(filenames) if f.endswith(suffixes)]
    return out


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to dashes."""
    text = re.sub(r"[`*]", "", heading.strip().lower())
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def headings(path: Path) -> set[str]:
    """The headings of a markdown file, as written (without #, backticks) and lower-cased."""
    out, fenced = set(), False
    for line in path.read_text().splitlines():
        if line.startswith("```"):
            fenced = not fenced
        elif not fenced and re.match(r"#{1,6} ", line):
            out.add(line.lstrip("#").strip().replace("`", "").lower())
    return out


def anchors(path: Path) -> set[str]:
    return {_slug(h) for h in headings(path)}


# --------------------------------------------------------------------------- the parameter page
def test_the_parameter_page_is_what_the_command_generates():
    from tdcqp_bringup import paramdoc
    page = ROOT / "docs" / "parameters.md"
    assert page.read_text() == paramdoc.markdown(), (
        "docs/parameters.md is stale: run `tdcqp params --markdown > docs/parameters.md`")


def test_the_parameter_page_lists_every_parameter_with_unit_or_range():
    from tdcqp_bringup import paramdoc
    text = (ROOT / "docs" / "parameters.md").read_text()
    for node, package, module, config, _what in paramdoc.NODES:
        assert f"## {node}" in text
        for name, type_, default, unit, rng, live, _d in paramdoc.node_rows(module, package, config):
            assert f"| `{name}` |" in text, (node, name)
            assert default != "", (node, name, "no default in", config)
            if type_ in ("float", "int", "float[]"):
                assert rng, (node, name, "no range")


def test_the_cli_prints_the_page(capsys):
    from tdcqp_bringup import cli, paramdoc
    assert cli.main(["params", "--markdown"]) == 0
    assert capsys.readouterr().out == paramdoc.markdown()


# --------------------------------------------------------------------------- references
#: `README "Heading"`, `src/hexa_sim/README.md "Heading"`, `docs/x.md "Heading"` (quotes may be escaped)
_SECTION_REF = re.compile(r'((?:[\w.-]+/)*(?:README(?:\.md)?|docs/[\w.-]+\.md))\s*\(?\\?"([^"\\\n]{2,100})\\?"')
_DOCS_PATH = re.compile(r"(?<![\w/.-])((?:\.\./)*docs/[\w.-]+\.(?:md|png))")
#: a test file named from the root: src/<pkg>/test/X.py, tests/integration/X.py, tests/support/X.py
_TEST_PATH = re.compile(r"(?<![\w/.-])((?:src/[\w-]+/test|tests(?:/[\w-]+)?)/[\w.-]+\.py)")
_MD_LINK = re.compile(r"\]\(([^)\s]+)\)")


def _resolve(target: str, source: Path) -> Path | None:
    if target in ("README", "README.md"):
        return ROOT / "README.md"
    name = target if target.endswith(".md") else target + ".md"
    for base in (ROOT, source.parent):
        p = (base / name).resolve()
        if p.is_file():
            return p
    return None


def _reference_sources() -> list[Path]:
    return [p for p in tree_files(".md", ".py", ".yaml", ".txt", ".xml", "Makefile") if p.name != "test_docs.py"]


def test_every_section_reference_resolves_to_a_file_and_a_heading():
    bad = []
    for src in _reference_sources():
        for n, line in enumerate(src.read_text(errors="replace").splitlines(), 1):
            for target, heading in _SECTION_REF.findall(line):
                path = _resolve(target, src)
                if path is None:
                    bad.append(f"{src.relative_to(ROOT)}:{n}: {target} does not exist")
                elif heading.replace("`", "").lower() not in headings(path):
                    bad.append(f"{src.relative_to(ROOT)}:{n}: no heading \"{heading}\" in {path.relative_to(ROOT)}")
    assert not bad, "\n".join(bad)


def test_every_docs_path_exists():
    bad = []
    for src in _reference_sources():
        for n, line in enumerate(src.read_text(errors="replace").splitlines(), 1):
            for target in _DOCS_PATH.findall(line):
                rel = target.lstrip("./")
                if not (ROOT / rel).is_file() and not (src.parent / target).resolve().is_file():
                    bad.append(f"{src.relative_to(ROOT)}:{n}: {target}")
            bad += [f"{src.relative_to(ROOT)}:{n}: {t}" for t in _TEST_PATH.findall(line) if not (ROOT / t).is_file()]
    assert not bad, "\n".join(bad)


def test_every_markdown_link_resolves():
    bad = []
    for src in tree_files(".md"):
        text = re.sub(r"```.*?```", "", src.read_text(), flags=re.S)
        for target in _MD_LINK.findall(text):
            if re.match(r"[a-z]+:", target):        # http:, https:, mailto:
                continue
            path_part, _, anchor = target.partition("#")
            path = (src.parent / path_part).resolve() if path_part else src
            if not path.exists():
                bad.append(f"{src.relative_to(ROOT)}: {target}: no such file")
            elif anchor and path.suffix == ".md" and anchor not in anchors(path):
                bad.append(f"{src.relative_to(ROOT)}: {target}: no such heading")
    assert not bad, "\n".join(bad)


# --------------------------------------------------------------------------- the shape of the docs
def test_the_readme_is_short_and_every_package_has_one():
    assert len((ROOT / "README.md").read_text().splitlines()) <= 250
    for pkg in PACKAGES:
        lines = (ROOT / "src" / pkg / "README.md").read_text().splitlines()
        assert 60 <= len(lines) <= 150, (pkg, len(lines))


def test_the_readme_cites_no_path_outside_the_repository():
    for src in tree_files(".md"):
        assert "../shared/" not in src.read_text(), src


# --------------------------------------------------------------------------- no history in the tree
#: the words a development log uses (spelled in pieces so that this file does not match itself)
_HISTORY = re.compile(r"(?<![\w])(" + "ses" + "sion|" + "hel" + "per|" + "iss" + r"ue [0-9]+)(?![\w])", re.I)


@pytest.mark.parametrize("suffix", [".md", ".py", ".yaml"])
def test_the_tree_speaks_of_the_project_only(suffix):
    hits = []
    for src in tree_files(suffix):
        for n, line in enumerate(src.read_text(errors="replace").splitlines(), 1):
            if _HISTORY.search(line):
                hits.append(f"{src.relative_to(ROOT)}:{n}: {line.strip()[:120]}")
    assert not hits, "\n".join(hits)
