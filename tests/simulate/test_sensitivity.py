"""The sensitivity and culprit sections (issue 21, ``mrm_codegen/simulate/sensitivity.py``, ``tools/sensitivity.py``)
and ``specs/paper_minfix.toml``.

The full run (about 40 runs of 80 s) is the tool's ``--check``, not a test; here: the marker replacement, the
variants being exactly the edits they claim (validated specs, nothing else changed), the culprit elements
covering every reference/paper difference, the committed minfix spec being the paper with exactly the fixes
the committed section names, and one short run through the runner and the section writer.
"""

from __future__ import annotations

import re
import tomllib

import pytest
from tests_paths import ROOT, SPECS

from mrm_codegen.simulate import sensitivity as sv
from mrm_codegen.simulate import sensitivity_report as rep
from mrm_codegen.simulate.scenario import timing

DOC = ROOT / "docs" / "simulation.md"
COMMAND = "python tools/sensitivity.py --write"


def test_replace_section_replaces_only_between_the_markers():
    start, end = rep.markers("x", "cmd")
    text = f"head\n{start}\nold\nlines\n{end}\ntail {end[:5]}\n"
    out = rep.replace_section(text, start, end, "new\n")
    assert out == f"head\n{start}\nnew\n{end}\ntail {end[:5]}\n"
    assert rep.section_of(out, start, end) == "new\n"
    assert rep.replace_section(out, start, end, "new\n") == out  # idempotent: --check compares this text
    with pytest.raises(ValueError):
        rep.replace_section(text + start, start, end, "x")  # a second start marker
    with pytest.raises(ValueError):
        rep.replace_section(f"{end}\n{start}\n", start, end, "x")  # wrong order


def test_the_document_has_each_generated_section_once():
    import importlib.util

    spec = importlib.util.spec_from_file_location("mrm_tools_sensitivity", ROOT / "tools" / "sensitivity.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    assert tool.COMMAND == COMMAND
    text = DOC.read_text(encoding="utf-8")
    for name in tool.SECTIONS:
        start, end = rep.markers(name, COMMAND)
        assert text.count(start) == 1 and text.count(end) == 1
        assert rep.section_of(text, start, end).strip(), f"the {name} section is empty: run {COMMAND}"


def _only_differs_in(doc: dict, base: dict, keys: set[str]) -> None:
    assert set(sv.differences(doc, base)) == keys


def test_culprit_elements_are_the_reference_paper_differences():
    ref, pap = sv.document("reference.toml"), sv.document("paper.toml")
    diff = sv.differences(ref, pap)
    assert set(diff) == {k for keys in sv.ELEMENTS.values() for k in keys}
    assert diff["interpretation.utility_u"] == ("u3", "full") and diff["interpretation.u2_sgn"] == (True, False)
    printed, fixed = sv.culprit_variants()
    assert [v.key for v in printed][:2] == ["reference", "+E9 model"] and (len(printed), len(fixed)) == (9, 10)
    assert sv.expand("A10 + A13") == ("A10", "A13 basis", "A13 init")
    for v in printed[1:]:
        keys = {k for e in sv.expand(v.key[1:]) for k in sv.ELEMENTS[e]}
        _only_differs_in(v.document(), ref, keys)
        _only_differs_in(v.document(), pap, set(diff) - keys)  # the paper's value, nothing else
    for v in fixed[1:]:
        keys = {k for e in sv.expand(v.key[1:]) for k in sv.ELEMENTS[e]}
        _only_differs_in(v.document(), ref, set(diff) - keys)
        _only_differs_in(v.document(), pap, keys)


def test_a_new_difference_without_an_element_is_refused(monkeypatch):
    elements = dict(sv.ELEMENTS)
    elements.pop("E4")
    monkeypatch.setattr(sv, "ELEMENTS", elements)
    with pytest.raises(ValueError, match="u2_sgn"):
        sv.culprit_variants()


def test_sensitivity_variants_are_the_edits_they_name():
    variants = {v.key: v for v in sv.sensitivity_variants()}
    nominal = variants["nominal"].spec()
    t05, t1 = variants["T_0.5ms"].spec(), variants["T_1ms"].spec()
    assert (t05.controller.sample_period, t1.controller.sample_period) == (5e-4, 1e-3)
    assert [timing(s, 1.0)[2] for s in (nominal, t05, t1)] == [5, 10, 20]  # RK4 steps of 50 us per sample
    enc = variants["encoders"].spec().plant.sensors
    assert (enc.link_bits, enc.motor_lines) == (23, 8000) and nominal.plant.sensors.link_bits == 19
    link, motor = variants["link_bits"].spec().plant.sensors, variants["motor_lines"].spec().plant.sensors
    assert (link.link_bits, link.motor_lines, motor.link_bits, motor.motor_lines) == (23, 500, 19, 8000)
    smooth = variants["sgn_smoothing"].spec()
    assert smooth.interpretation.friction_sgn_smoothing == nominal.plant.friction.smoothing == 5e-3
    assert nominal.interpretation.friction_sgn_smoothing == 0.0
    assert variants["no_collisions"].spec().plant.collisions.mode == "none"
    assert not variants["ideal_sensors"].quantised and variants["ideal_sensors"].edits == ()
    assert variants["u3_off"].ablations == variants["link_bits_u3_off"].ablations == ("u3",)
    assert variants["link_bits_u3_off"].edits == variants["link_bits"].edits
    ref = sv.document("reference.toml")
    for v in variants.values():
        _only_differs_in(v.document(), ref, {k for k, _ in v.edits})


def _named_fixes() -> list[str]:
    """The keys of the committed section's "Minimal fix set" line."""
    start, end = rep.markers("culprit", COMMAND)
    body = rep.section_of(DOC.read_text(encoding="utf-8"), start, end)
    line = next(ln for ln in body.splitlines() if ln.startswith("Minimal fix set:"))
    return re.findall(r"`([a-z_.A-Z0-9]+)`", line)


def test_paper_minfix_is_the_paper_with_exactly_the_fixes_the_section_names():
    from mrm_codegen.validation import load_valid_spec

    spec = load_valid_spec(SPECS / "paper_minfix.toml")
    minfix = tomllib.loads((SPECS / "paper_minfix.toml").read_text(encoding="utf-8"))
    paper, ref = sv.document("paper.toml"), sv.document("reference.toml")
    keys = _named_fixes()
    assert keys, "the culprit section names no fix"
    diff = sv.differences(minfix, paper)
    assert sorted(diff) == sorted(keys)
    assert all(diff[k][0] == sv.leaves(ref)[k] for k in keys)  # each fixed to the reference's value
    assert minfix["meta"]["name"] == "paper_minfix"
    header = (SPECS / "paper_minfix.toml").read_text(encoding="utf-8").split("[meta]")[0]
    for k in keys:
        assert k in header, f"the header comment does not explain {k}"
    assert "docs/simulation.md" in header
    # the keys are whole elements of the culprit table
    fixes = [e for e, ks in sv.ELEMENTS.items() if set(ks) <= set(keys)]
    assert sorted(k for e in fixes for k in sv.ELEMENTS[e]) == sorted(keys)
    assert not sv.differences(minfix, sv.minfix_document(fixes))
    assert spec.interpretation.utility_u == ("u3" if "interpretation.utility_u" in keys else "full")
    from mrm_codegen.spec import parse_spec
    from mrm_codegen.spec.dump import dump_spec

    assert parse_spec(dump_spec(spec)) == spec  # what `mrm-codegen spec` prints reads back (as the shipped specs)


def test_short_runs_through_the_runner_and_the_section_writer():
    """6 s (past the 5-s steady start): ideal sensors must give a smaller mean |ė| than the quantised loop
    (the count noise is its main part, docs/simulation.md Acceptance), and the marks follow the numbers."""
    variants = [v for v in sv.sensitivity_variants() if v.key in ("nominal", "ideal_sensors")]
    runner = sv.Runner(6.0)
    nominal, ideal = runner.run(variants)
    assert runner.run(variants[:1])[0] is nominal and runner.runs == 2  # remembered, not rerun
    assert nominal.tracks and ideal.tracks
    for j in ("joint1", "joint2"):
        assert ideal.joints[j]["mean_abs_edot"] < 0.5 * nominal.joints[j]["mean_abs_edot"]
        assert nominal.joints[j]["steady_max_abs_e"] < 2e-3
    text = rep.sensitivity_section([nominal, ideal], None, {"spec": "specs/reference.toml", "duration_s": 6.0,
                                                            "seed": 1, "n_collisions": 2})
    rows = [ln for ln in text.splitlines() if ln.startswith("| nominal") or ln.startswith("| ideal")]
    assert len(rows) == 2
    for o, row in zip((nominal, ideal), rows, strict=True):
        ed = o.joints["joint1"]["steady_max_abs_edot"]
        assert f"{ed:.2g} {'✓' if ed < 1e-3 else '✗'}" in row
    assert "steady \\|e\\| < 0.002 on both joints: nominal (the shipped spec), ideal sensors" in text


def test_paper_minfix_tracks_where_the_paper_does_not():
    """8 s are enough to tell them apart: the printed paper's joint 1 is off by 0.8 rad by then (the reference
    amplitude covered so far is 0.25 rad), the minfix spec within 1.4e-3 rad (measured; 80 s: the culprit
    section). A factor of ~500, far beyond the count-level chaos of one draw."""
    runner = sv.Runner(8.0)
    paper, minfix = runner.run([sv.Variant("paper", "", "paper.toml"), sv.Variant("minfix", "", "paper_minfix.toml")])
    assert paper.diverged is None and paper.checks["max_abs_e"][0] > 0.1
    assert minfix.tracks and max(minfix.checks["max_abs_e"]) < 5e-3


def test_lost_and_diverged_runs_are_marked_not_passed_or_failed():
    v = sv.Variant("x", "x", "reference.toml")
    diverged = sv.Outcome(v, "proposed", diverged={"t_s": 0.028, "joint": 2, "reason": "r"})
    m = {"mean_abs_e": 0.7, "mean_abs_edot": 0.2, "steady_max_abs_e": 0.9, "steady_max_abs_edot": 0.3}
    lost = sv.Outcome(v, "proposed", {"joint1": dict(m), "joint2": {**m, "steady_max_abs_e": 1e-4}},
                      {"max_abs_e": [0.8, 0.1], "reference_amplitude": [0.52, 0.79], "tracking_lost": [True, False]})
    rows = rep.sensitivity_table([diverged, lost], "proposed")[2:]
    assert rows[0] == "| x | 1 | — | — | — | — | **diverged** at t = 0.028 s (joint 2) |"
    assert "**tracking lost** (max \\|e\\| 0.8 rad)" in rows[2] and "✓" not in rows[2] and "✗" not in rows[2]
    assert "0.0001 ✓" in rows[3]  # the other joint of a lost run keeps its figures
    assert not diverged.tracks and not lost.tracks and rep._share(lost) == "154 % / 13 %"
    table = rep.culprit_table([lost], "printed element")
    assert table[-1].endswith("| **tracking lost** (joint 1) |")
