"""The run-time parameter contract (backends.contract.DIVISOR_RANGE) keeps every parameter-only
denominator of the step a normal float32 number, so no reciprocal in the generated code divides by 0
or overflows, whatever parameters check_params accepts.

The package finds parameter-only denominators once (``schedule.divisor_sites``, listed with the guards
by ``contract.checked_params``). :func:`parameter_denominators` here is an *independent* oracle, kept in
the tests only: it inlines the parameter-only intermediates down to the raw parameters and returns each
denominator as an expression of them, so the tests can evaluate it at the corners of the range."""

from __future__ import annotations

import itertools

import mpmath as mp
import pytest
import sympy as sp
from tests_paths import SPECS

from mrm_codegen.backends import contract
from mrm_codegen.spec import load_spec
from mrm_codegen.symbolic.controller import build_init, build_step
from mrm_codegen.symbolic.ir import Function
from mrm_codegen.symbolic.layout import Structure

FLT_MIN_NORMAL = mp.mpf(2) ** -126
FLT_MAX = (2 - mp.mpf(2) ** -23) * mp.mpf(2) ** 127


def parameter_denominators(fn: Function, port: str = "params") -> tuple[set[sp.Symbol], list[sp.Expr]]:
    """(raw parameters that are a denominator themselves, the distinct compound parameter-only
    denominators of ``fn`` in order of first use, written in the raw parameters)."""
    raw = set(fn.port(port).values)
    inlined: dict[sp.Symbol, sp.Expr] = {}
    for a in fn.body:
        if a.expr.free_symbols and a.expr.free_symbols <= (raw | set(inlined)):
            inlined[a.target] = a.expr.xreplace(inlined)
    direct: set[sp.Symbol] = set()
    found: list[sp.Expr] = []
    exprs = [a.expr for a in fn.body] + [sp.sympify(v) for p in fn.outputs for v in p.values]
    for e in exprs:
        for node in sp.preorder_traversal(e):
            if not (isinstance(node, sp.Pow) and node.exp.is_negative):
                continue
            base = node.base
            if not base.free_symbols or not base.free_symbols <= (raw | set(inlined)):
                continue  # a literal, or a denominator that depends on more than the parameters
            if base in raw:
                direct.add(base)
                continue
            value = base.xreplace(inlined)
            if value not in found:
                found.append(value)
    return direct, found


def _functions(spec_name: str) -> tuple[Function, Function]:
    st = Structure.from_spec(load_spec(SPECS / spec_name))
    return build_step(st), build_init(st)


@pytest.mark.parametrize("spec_name", ["reference.toml", "paper.toml"])
def test_the_one_list_holds_every_parameter_only_denominator(spec_name):
    """Every raw parameter of a parameter-only denominator (direct, or inside one) of step or init is in
    ``contract.checked_params``, the list check_params, the manifest, the validation and fuzz/ read."""
    step, init = _functions(spec_name)
    checked = {cp.name for cp in contract.checked_params(step, init)}
    for fn in (step, init):
        direct, dens = parameter_denominators(fn)
        used = {str(s) for s in direct} | {str(s) for d in dens for s in d.free_symbols}
        assert used <= checked, f"{fn.name}: {sorted(used - checked)} divide but are not checked"
    assert {f"j{i + 1}_{g}" for i in range(2) for g in contract.GUARD_PARAMS} <= checked


@pytest.mark.parametrize("spec_name", ["reference.toml", "paper.toml"])
@pytest.mark.parametrize("which", ["step", "init"])
def test_denominators_stay_normal_over_the_divisor_range(spec_name, which):
    step, init = _functions(spec_name)
    fn = step if which == "step" else init
    checked = {cp.name for cp in contract.checked_params(step, init)}
    _, dens = parameter_denominators(fn)
    lo, hi = (mp.mpf(v) for v in contract.DIVISOR_RANGE)
    assert dens or which == "init"
    for d in dens:
        free = sorted(d.free_symbols, key=str)
        assert {str(s) for s in free} <= checked, f"{d} uses unchecked parameters"
        f = sp.lambdify(free, d, "mpmath")
        # products and sums of positive parameters and constants are monotone in each: corners suffice
        assert sp.simplify(d).is_positive is not False
        for corner in itertools.product((lo, hi), repeat=len(free)):
            v = f(*corner)
            assert FLT_MIN_NORMAL <= abs(v) <= FLT_MAX, f"{d} = {v} at {corner}"


def test_a_raw_divisor_product_outside_the_range_would_be_caught():
    """The test above can fail: with the range widened to [2^-70, 2^70], B_i = 1/(gear I_m) leaves the
    float32 normal range (2^-140 < 2^-126)."""
    step, _ = _functions("reference.toml")
    _, dens = parameter_denominators(step)
    lo, hi = mp.mpf(2) ** -70, mp.mpf(2) ** 70
    bad = []
    for d in dens:
        free = sorted(d.free_symbols, key=str)
        f = sp.lambdify(free, d, "mpmath")
        for corner in itertools.product((lo, hi), repeat=len(free)):
            if not FLT_MIN_NORMAL <= abs(f(*corner)) <= FLT_MAX:
                bad.append(d)
                break
    assert bad


def test_a_parameter_left_out_of_the_one_list_would_be_caught():
    """The first test can fail: the oracle finds j1_gear in a denominator, so a list without it fails."""
    step, init = _functions("reference.toml")
    direct, dens = parameter_denominators(step)
    used = {str(s) for s in direct} | {str(s) for d in dens for s in d.free_symbols}
    checked = {cp.name for cp in contract.checked_params(step, init)} - {"j1_gear"}
    assert "j1_gear" in used - checked


def test_divisor_sites_address_the_parameter_port_by_name():
    """A port's position does not matter: the finder takes the port's name (here params comes first)."""
    from mrm_codegen.backends.schedule import divisor_sites
    from mrm_codegen.symbolic.ir import Builder, PortBuilder

    pb, xb = PortBuilder("params", "p"), PortBuilder("x", "x")
    a, b = pb.add("a", "1", "a"), pb.add("b", "1", "b")
    x = xb.add("x", "1", "x")
    params, xs = pb.freeze(), xb.freeze()
    bld = Builder()
    y = bld.let("y", x / (a * b) + b * x, "(1)", "y")
    out = PortBuilder("y", "y")
    out.add("y", "1", "y", y)
    fn = bld.function("f", "f", ("(1)",), (params, xs), (out.freeze(),))
    assert divisor_sites(fn, "params") == {0: "(1)", 1: "(1)"}
    assert divisor_sites(fn, "x") == {}
    with pytest.raises(KeyError, match="no input port 'jparams'"):
        divisor_sites(fn, "jparams")
