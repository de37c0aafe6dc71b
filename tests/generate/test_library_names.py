"""docs/embedded.md's table of library names per ``--precision`` (issue 22) against the build files
``generate`` writes: every name in a row is a target of that output's Makefile, target Makefile or
CMakeLists.txt, read from the files' rules here, not from the code that names them."""

from __future__ import annotations

import re

import pytest
from tests_paths import ROOT

from mrm_codegen.backends.c import targets
from mrm_codegen.backends.c.build_system import build_system_files
from mrm_codegen.options import Options

DOC = ROOT / "docs" / "embedded.md"
HEADER = "| `--precision` | `make` (static, `c/Makefile`) |"
TARGETS = ("cortex-m4f", "cortex-m7")


def _doc_rows() -> dict[str, list[str]]:
    """precision → the table's cells (backticks kept) after the precision column."""
    lines = DOC.read_text().splitlines()
    start = next(k for k, line in enumerate(lines) if line.startswith(HEADER))
    rows = {}
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        rows[re.match(r"`(\w+)`", cells[0]).group(1)] = cells[1:]
    return rows


def _make_targets(makefile: str) -> set[str]:
    """The explicit targets of a Makefile's rules (``name: prerequisites``)."""
    return {m.group(1) for m in re.finditer(r"^([^\s:#=]+):(?!=)", makefile, re.MULTILINE)}


def _cmake_targets(cmake: str) -> set[str]:
    """The ALIAS targets a CMakeLists.txt defines (what a consumer links) and its project name."""
    names = set(re.findall(r"add_library\((\S+) ALIAS", cmake))
    return names | set(re.findall(r"^project\((\w+)", cmake, re.MULTILINE))


def _names(cell: str) -> list[str]:
    return re.findall(r"`([^`]+)`", cell)


def test_the_table_has_every_precision():
    assert set(_doc_rows()) == {"both", "double", "single"}


@pytest.mark.parametrize("precision", ["both", "double", "single"])
def test_documented_names_are_the_build_files_targets(precision):
    static, shared, cmake, *per_target = _doc_rows()[precision]
    precs = list(Options.parse(precision, both=True).precisions)
    host = build_system_files(precs, None)
    make = _make_targets(host["c/Makefile"])
    assert _names(static) == [n for n in sorted(make) if n.endswith(".a")]  # the one static library
    assert _names(shared) == [n for n in sorted(make) if n.endswith(".so")]
    assert set(_names(cmake)) == _cmake_targets(host["c/CMakeLists.txt"])
    for name, cell in zip(TARGETS, per_target, strict=True):
        t = targets.TARGETS[name]
        if not set(t.precisions) & set(precs):
            assert cell == "refused (exit 2)"
            continue
        mk = build_system_files(precs, t)[f"c/{targets.makefile_name(t)}"]
        assert _names(cell) == [n for n in sorted(_make_targets(mk)) if n.endswith(".a")], (name, cell)


def test_the_build_command_names_the_static_library_of_the_committed_output():
    """The copy-and-make example runs on the committed generated/c (both precisions): its target exists."""
    make = _make_targets((ROOT / "generated" / "c" / "Makefile").read_text())
    commands = re.findall(r"make -C generated/c (\S+)", DOC.read_text())
    assert commands and set(commands) <= make
