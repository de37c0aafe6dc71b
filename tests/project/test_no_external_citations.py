"""No file of the repository cites the implementation notes (a document that is not in the repository) as
a source: docs, reports, specs, code and tests cite the project's own docs (docs/conditions.md §…,
docs/plant.md §…, docs/baseline.md, docs/decisions.md ids) instead."""

from __future__ import annotations

import re
import subprocess

from tests_paths import ROOT

#: "notes §3.2", "notes 5.1", "notes E10", "notes I3", "(notes)", "the notes' map (§1)", "as the notes",
#: and the file itself
CITATION = re.compile(
    r"\bnotes?\s*§"
    r"|\bnotes\s+(?:\d|[EAI]\d|§)"
    r"|\(notes\)"
    r"|\bnotes'\s*(?:[\w-]+\s+){0,3}\(?§"
    r"|\b(?:as|in|of|by) the notes\b"
    r"|shared/notes|paper-notes",
    re.IGNORECASE,
)
#: this file (it must spell the patterns), and the traceability test's optional cross-check of its equation
#: roles against the notes file when that happens to sit next to the repository (skipped otherwise; a check,
#: not a citation a reader is sent to)
EXEMPT = {"tests/project/test_no_external_citations.py", "tests/project/test_traceability.py"}


def _files() -> list[str]:
    out = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"], cwd=ROOT,
                         capture_output=True, text=True, check=True).stdout
    return [f for f in out.splitlines() if f not in EXEMPT and (ROOT / f).is_file()]


def citations(text: str) -> list[str]:
    return [m.group(0) for m in CITATION.finditer(text)]


def test_the_pattern_catches_the_citations_it_is_for():
    cited = ["(notes §3.2)", "notes 5.1", "notes 3.6", "notes E10", "notes I3", "notes §2.9 I2", "(notes)",
             "role in the notes' equation map (§1)", "as the notes say", "../shared/notes/paper-notes.md"]
    for text in cited:
        assert citations(text), text
    for text in ("release notes.txt", "notes: list[str]", "keep me", "docs/conditions.md §1", "footnotes 3"):
        assert not citations(text), text


def test_no_file_cites_the_notes():
    found = []
    for name in _files():
        text = (ROOT / name).read_bytes().decode("utf-8", errors="ignore")
        for lineno, line in enumerate(text.splitlines(), 1):
            if citations(line):
                found.append(f"{name}:{lineno}: {line.strip()[:100]}")
    assert found == [], f"{len(found)} citations of the notes, e.g. " + "; ".join(found[:8])
