"""The parameters each required condition declares it reads (mrm_codegen/verify/dependence.py), checked against
verify's own evaluation by perturbation: tune counts a condition in a search's margin, and gives it a constraint
of its own, from these declarations alone.

- complete: a tunable parameter a family does not declare leaves each of its conditions' verdict and margin
  bit-identical when it changes (the property tune relies on);
- not padded: every parameter a family declares moves one of its conditions materially on the reference spec
  (a verdict, or a margin by more than :data:`MATERIAL` relative), by one of the factors tried (a min() in the
  condition, or a margin kept to a few certified digits, can hide a small change: (C4) picks the smaller of Q/2
  and R/B², quantisation's gains are kept to 7 digits; γ_ip moves rho and Q through the critic's initial weights,
  by 1e-12 at ×1.25 and 2e-6 / 1e-3 at ×1e-3, where the game is near its threshold; γ_iv moves rho's margin,
  the (24) pole, only through the enclosure of the other modes until one of them dominates: 2e-8 at ×1e4, and
  rho is DISPROVED at ×1e6).

The conditions are evaluated at tune's own tolerance (``rel_tol`` 1e-10 of ``tune``/``task.evaluate``).
"""

from __future__ import annotations

import copy
import inspect
from typing import Any

import pytest

from mrm_codegen.errors import UserError
from mrm_codegen.symbolic.layout import joint_param_fields
from mrm_codegen.tune import space, task
from mrm_codegen.validation import load_valid_spec
from mrm_codegen.verify import dependence

#: the factors a parameter is scaled by on every joint: a small change first, then decades each way (a factor
#: the spec validation refuses, e.g. γ_ip below the game's threshold, is skipped)
FACTORS = (1.25, 1e-3, 100.0, 1e4)
#: tune's tolerance for the certified conditions (mrm_codegen/tune/task.py evaluate, tune/search.py run_tune)
REL_TOL = inspect.signature(task.evaluate).parameters["rel_tol"].default
#: a margin change that counts as moving the condition: ten times the tolerance the margins are certified to
MATERIAL = 10 * REL_TOL

Rows = dict[str, tuple[str, Any]]


def _rows(doc: dict[str, Any]) -> Rows:
    """verdict and margin of each required condition: what tune reads of a row."""
    return {r["id"]: (r["verdict"], r["margin"]) for r in task.condition_rows(doc, task.CONDITION_CHECKS, REL_TOL)}


def moved_families(base: Rows, changed: Rows) -> set[str]:
    """The families with a condition whose verdict or margin differs (bit for bit) between two evaluations."""
    assert base.keys() == changed.keys()
    return {dependence.family(cid) for cid in base if changed[cid] != base[cid]}


def materially_moved(base: Rows, changed: Rows) -> set[str]:
    """The families with a condition whose verdict changed or whose margin moved by more than MATERIAL relative
    (a margin appearing or vanishing counts)."""
    out = set()
    for cid, (verdict, margin) in base.items():
        v2, m2 = changed[cid]
        moved = v2 != verdict or (margin is None) != (m2 is None) or (
            margin is not None and abs(m2 - margin) > MATERIAL * max(abs(margin), 1e-300))
        if moved:
            out.add(dependence.family(cid))
    return out


def undeclared(moved: set[str], name: str, reads: dict[str, frozenset[str]]) -> set[str]:
    """The families ``name`` moved without declaring it."""
    return {fam for fam in moved if name not in reads.get(fam, frozenset())}


def test_the_check_finds_a_missing_declaration():
    """The comparison itself, on made-up rows: a family that moves without declaring the parameter is found,
    one that declares it is not."""
    base = {"rho[j1]": ("PROVED", 0.1), "rho[j2]": ("PROVED", 0.1), "T1a[j1]": ("PROVED", 0.5)}
    changed = {**base, "rho[j2]": ("PROVED", 0.2)}
    moved = moved_families(base, changed)
    assert moved == {"rho"}
    assert undeclared(moved, "alpha_e", {"rho": frozenset({"alpha_e"})}) == set()
    assert undeclared(moved, "alpha_e", {"rho": frozenset({"gamma_iv"})}) == {"rho"}
    assert materially_moved(base, changed) == {"rho"}  # 0.1 -> 0.2
    assert materially_moved(base, {**base, "rho[j2]": ("PROVED", 0.1 * (1 + MATERIAL / 2))}) == set()
    assert materially_moved(base, {**base, "T1a[j1]": ("DISPROVED", 0.5)}) == {"T1a"}


def _scaled(doc: dict[str, Any], path: str, factor: float) -> dict[str, Any]:
    out = copy.deepcopy(doc)
    v = space.get_field(out, path)
    space.set_field(out, path, [x * factor for x in v] if isinstance(v, list) else v * factor)
    return out


@pytest.mark.slow
def test_every_tunable_parameter_moves_exactly_the_families_that_declare_it(reference_spec):
    doc = space.document(reference_spec)
    base = _rows(doc)
    reads = dict(dependence.reads())
    assert {dependence.family(cid) for cid in base} <= reads.keys(), "a required family without a declaration"
    source = {f.name: f.source for f in joint_param_fields()}
    problems = []
    for name in dependence.tunable():
        declared = {fam for fam, names in reads.items() if name in names}
        moved: set[str] = set()
        for factor in FACTORS:
            try:
                rows = _rows(_scaled(doc, source[name], factor))
            except UserError:
                continue
            m = moved_families(base, rows)
            problems += [f"{name} x{factor:g} moves {fam} (not declared)" for fam in sorted(undeclared(m, name, reads))]
            moved |= materially_moved(base, rows)
            if declared <= moved:
                break
        problems += [f"{name}: declared by {fam}, which no factor moved materially" for fam in sorted(declared - moved)]
    assert not problems, "; ".join(problems)


def test_tune_reads_the_declarations():
    """tune's constraint families and its search margin come from the declarations (not a table of its own)."""
    from mrm_codegen.tune import search

    assert search.FAMILIES == (*dependence.gain_families(), "plant")
    rows = [{"id": "rho[j1]", "verdict": "PROVED", "margin": 1e-4}, {"id": "T1a[j1]", "verdict": "PROVED",
                                                                     "margin": 0.3}]
    assert task.search_margin(rows, frozenset({"W_bar"})) == (0.3, "T1a[j1]")  # W_bar does not move rho
    assert task.search_margin(rows, frozenset({"alpha_iv"})) == (1e-4, "rho[j1]")


def test_tunable_parameters_are_the_gains_and_cost_tables():
    spec = load_valid_spec(None)
    names = set(dependence.tunable())
    assert {f for f in vars(spec.gains)} | {"Q", "R"} == names
