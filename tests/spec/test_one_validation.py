"""One validation, the same in every command (issue 9 item 4): ``spec``, ``generate``, ``verify`` and
``simulate`` accept and refuse the same specs, with the identical one-line message naming the spec file.

Refusals: the whole malformed-spec corpus (``tests/malformed_specs``: every rule class of the loader and of
:mod:`mrm_codegen.validation`, including cost.R = 2e12, a non-planar arm and the guards) through all four
commands, in-process. Acceptance: a spec with oblique planar axes (0.8, 0.6, 0) (the shipped default is
accepted throughout the other test files).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from tests_paths import SPECS, load_tool

from mrm_codegen.errors import SpecError
from mrm_codegen.spec.loader import DEFAULT_SOURCE, read_document
from mrm_codegen.validation import load_valid_spec

pytestmark = [pytest.mark.compile]

corpus = load_tool("malformed_corpus")
CASES = corpus.spec_cases()

#: each command as cheap as it goes: one precision, 50 ms of simulation of the proposed method only
COMMANDS: dict[str, list[str]] = {
    "spec": ["spec"],
    "generate": ["generate", "--out", "{out}", "--precision", "double"],
    "verify": ["verify", "--out", "{out}"],
    "simulate": ["simulate", "--out", "{out}", "--duration", "0.05", "--method", "proposed", "--quiet"],
    "fmu": ["fmu", "--out", "{out}"],
}


def run(command: str, spec: Path | None, out: Path) -> corpus.Outcome:
    argv = [a.replace("{out}", str(out)) for a in COMMANDS[command]]
    return corpus.run_cli(argv + ([] if spec is None else ["--spec", str(spec)]))


def oblique_spec(tmp_path: Path) -> Path:
    """The reference spec with every axis (0.8, 0.6, 0): a unit vector in decimals, 1 + 4.4e-17 long in floats."""
    text = (SPECS / "reference.toml").read_text(encoding="utf-8")
    axis = "[[0.8, 0.6, 0.0], [0.8, 0.6, 0.0]]"
    for key in ("z_link", "z_motor"):
        old = f"{key} = [[0.0, 1.0, 0.0], [0.0, 1.0, 0.0]]"
        assert text.count(old) == 1
        text = text.replace(old, f"{key} = {axis}")
    path = tmp_path / "oblique.toml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize("case", CASES, ids=lambda p: p.stem)
def test_every_command_refuses_the_case_with_the_same_line(case: Path, tmp_path: Path) -> None:
    outcomes = {cmd: run(cmd, case, tmp_path / cmd) for cmd in COMMANDS}
    assert {cmd: o.rc for cmd, o in outcomes.items()} == dict.fromkeys(COMMANDS, 2)
    lines = {o.stderr for o in outcomes.values()}
    assert len(lines) == 1, lines
    line = lines.pop()
    expect, _ = corpus.read_header(case)
    assert corpus.problems_of(outcomes["spec"], f": {expect} = ") == ()
    # the message names the spec file (never a generic "spec:")
    assert line.startswith(f"mrm-codegen: error: {case}: "), line
    assert list(tmp_path.iterdir()) == []  # nothing written by any command


def test_the_issue_example_is_refused_by_name(tmp_path: Path) -> None:
    """cost.R = 2e12 with critic_init = "zero" used to pass `spec`, be refused by `generate` and crash
    `simulate`: now the loader's one validation refuses it, naming the file, the field and the range."""
    case = next(p for p in CASES if p.stem == "divisor_out_of_range")
    with pytest.raises(SpecError) as info:
        load_valid_spec(case)
    assert (info.value.path, info.value.value, info.value.source) == ("cost.R", 2e12, str(case))
    assert "[2^-40, 2^40]" in str(info.value) and "(64)" in str(info.value)


def test_the_shipped_default_has_a_stable_name() -> None:
    assert read_document(None)[1] == DEFAULT_SOURCE == "reference.toml (shipped default)"


def test_oblique_axes_are_accepted_by_every_command_and_property2_is_proved(tmp_path: Path) -> None:
    """Oblique planar axes (0.8, 0.6, 0): spec, generate and simulate accept them (exit 0), verify runs in
    full (about 20 s; a result, exit 0 or 1, not a refusal) and proves P2-axes (it used to DISPROVE it)."""
    spec = oblique_spec(tmp_path)
    for cmd in ("spec", "generate", "simulate"):
        o = run(cmd, spec, tmp_path / cmd)
        assert (o.rc, o.stderr) == (0, ""), (cmd, o)
    assert json.loads((tmp_path / "simulate" / "metrics.json").read_text())["methods"]["proposed"]["joint1"]
    o = run("verify", spec, tmp_path / "verify")
    assert o.rc in (0, 1) and o.stderr == "", o
    report = json.loads((tmp_path / "verify" / "report.json").read_text())
    p2 = next(c for c in report["conditions"] if c["id"] == "P2-axes")
    assert p2["verdict"] == "PROVED" and p2["margin"] == 0.0
