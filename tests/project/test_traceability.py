"""Traceability: docs/equations.md is generated from the code and current; every executed equation has an
implementation; every erratum/ambiguity has a decision whose quoted spec values are the shipped ones."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from tests_paths import ROOT, load_tool

from mrm_codegen.spec.schema import iter_fields

trace = load_tool("trace")
NOTES = ROOT.parent / "shared" / "notes" / "paper-notes.md"
REGENERATE = "docs/equations.md is stale: run `python tools/trace.py` and commit the result"


@pytest.fixture(scope="module")
def scanned() -> trace.Scan:
    return trace.scan()


def test_equations_md_is_up_to_date(scanned: trace.Scan) -> None:
    current = (ROOT / "docs" / "equations.md").read_text(encoding="utf-8")
    assert current == trace.render(scanned), REGENERATE


def test_every_executed_equation_has_an_implementation(scanned: trace.Scan) -> None:
    missing = [eq for eq in trace.equation_ids()
               if not trace.is_analysis(eq) and not scanned.implemented(eq) and eq not in trace.PENDING]
    assert missing == [], f"equations whose notes role is not analysis-only but no docstring/IR tag cites: {missing}"


def test_pending_list_only_holds_unimplemented_executed_equations(scanned: trace.Scan) -> None:
    """A PENDING entry becomes stale the moment the equation is implemented: remove it then."""
    for eq in trace.PENDING:
        assert not trace.is_analysis(eq), f"{eq} is analysis-only and needs no waiver"
        assert not scanned.implemented(eq), f"{eq} is implemented now: remove it from trace.PENDING"


def test_every_equation_of_the_paper_is_listed() -> None:
    expected = ([f"({k})" for k in range(1, 72)] + [f"(A{k})" for k in range(1, 8)]
                + [f"(B{k})" for k in range(1, 9)] + [f"(C{k})" for k in range(1, 5)])
    assert trace.equation_ids() == expected


def _notes_roles() -> dict[str, bool]:
    """Equation -> analysis-only? as the notes' equation map (§1) states it."""
    text = NOTES.read_text(encoding="utf-8")
    section = text.split("## 1. Equation map", 1)[1].split("## 2. Errata", 1)[0]
    roles = {}
    for line in section.splitlines():
        m = re.match(r"\* \*\*(\([^*]+\))\*\*(.*)", line)
        if m:
            for eq in re.findall(r"\(([0-9]+|[ABC][0-9]+)\)", m.group(1)):
                roles[f"({eq})"] = "analysis-only" in m.group(2).lower()
    return roles


@pytest.mark.skipif(not NOTES.exists(), reason="the implementation notes are not next to the repository")
def test_roles_agree_with_the_notes_equation_map() -> None:
    notes = _notes_roles()
    assert set(notes) == set(trace.equation_ids())
    assert {eq: trace.is_analysis(eq) for eq in notes} == notes


@pytest.mark.skipif(not NOTES.exists(), reason="the implementation notes are not next to the repository")
def test_item_ids_agree_with_the_notes() -> None:
    text = NOTES.read_text(encoding="utf-8")
    defined = set(re.findall(r"^\*\*([EA]\d+)\.", text, flags=re.M))
    assert defined == set(trace.ERRATA) | set(trace.AMBIGUITIES)
    assert {f"I{k}" for k in (1, 2, 3)} <= set(re.findall(r"^\*\*(I\d)\.", text, flags=re.M))


# --- decisions.md ------------------------------------------------------------------------------------------

DECISIONS = (ROOT / "docs" / "decisions.md").read_text(encoding="utf-8")


def _section(ident: str) -> str:
    m = re.search(rf'^### <a id="{ident}"></a>{ident}\..*?(?=^### |^## |\Z)', DECISIONS, flags=re.M | re.S)
    assert m is not None, f"docs/decisions.md has no section for {ident}"
    return m.group(0)


def test_decisions_cover_every_item() -> None:
    assert set(trace.decision_titles()) == set(trace.ERRATA + trace.AMBIGUITIES + trace.ITEMS)
    for ident in trace.ERRATA + trace.AMBIGUITIES + trace.ITEMS:
        assert "**Decision:**" in _section(ident), ident


def test_every_interpretation_switch_is_documented_under_its_item() -> None:
    for path, f in iter_fields():
        if not path.startswith("interpretation."):
            continue
        ids = re.findall(r"\b([EA]\d+)\b", f.metadata.get("ref", ""))
        assert ids, f"{path} names no erratum or ambiguity in its schema ref"
        for ident in ids:
            assert f"`{path}`" in _section(ident), f"decisions.md {ident} does not name the switch {path}"


VALUE_LINE = re.compile(r"\*\*(?:Switch|Spec):\*\* `([a-z_.A-Z0-9]+)` — reference `([^`]+)`, paper `([^`]+)`")


def test_quoted_spec_values_are_the_shipped_values() -> None:
    specs = trace.shipped_specs()
    quoted = VALUE_LINE.findall(DECISIONS)
    assert len(quoted) >= 30
    for path, ref, paper in quoted:
        assert (trace.spec_value_text(specs["reference"], path), trace.spec_value_text(specs["paper"], path)) \
            == (ref, paper), f"decisions.md quotes {path} = {ref} / {paper}"


# --- the scanner itself -------------------------------------------------------------------------------------

def test_citation_parser() -> None:
    assert trace.cited_equations("(52)/(64) the gradient, see (13) and (99)") == ["(52)", "(64)", "(13)"]
    assert trace.cited_equations("identifier normalisation (A5)") == []  # a bare (A5) is ambiguity A5
    assert trace.cited_equations("eqs. (B4), (B5) and eq. (C4)") == ["(B4)", "(B5)", "(C4)"]
    assert trace.leading_equations("(67) and (68) same form, unlike (57)") == {"(67)", "(68)"}
    assert trace.cited_ids("E9: clamp; eq. (A5) bound; A13 basis; E99") == ["E9", "A13"]


def test_scan_finds_planted_citations(tmp_path: Path) -> None:
    module = tmp_path / "planted.py"
    module.write_text('def law():\n    """(24) l = ė + α e, then (32)."""\n\n'
                      'def wire(b):\n    b.let("j1_u1", 0, "(32)", "note")\n')
    tests = tmp_path / "test_planted.py"
    tests.write_text('def test_law():\n    """Checks (24) and E4."""\n')
    result = trace.scan([module], [tests])
    assert result.primary["(24)"] == ["planted.law"]
    assert result.uses["(32)"] == ["planted.law"]
    assert result.ir["(32)"] == ["planted.wire: j1_u1"]
    assert result.tests["(24)"] == ["test_planted.py::test_law"]
    assert result.id_tests["E4"] == ["test_planted.py::test_law"]
    assert not result.implemented("(71)")
