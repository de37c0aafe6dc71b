"""The run-time parameter contract (backends.contract.DIVISOR_RANGE) keeps every parameter-only
denominator of the step a normal float32 number, so no reciprocal in the generated code divides by 0
or overflows, whatever parameters check_params accepts."""

from __future__ import annotations

import itertools

import mpmath as mp
import pytest
import sympy as sp
from tests_paths import SPECS

from mrm_codegen.backends import contract
from mrm_codegen.backends.schedule import divisor_parameters
from mrm_codegen.spec import load_spec
from mrm_codegen.symbolic.controller import build_init, build_step
from mrm_codegen.symbolic.guards import parameter_denominators
from mrm_codegen.symbolic.layout import Structure

FLT_MIN_NORMAL = mp.mpf(2) ** -126
FLT_MAX = (2 - mp.mpf(2) ** -23) * mp.mpf(2) ** 127


@pytest.mark.parametrize("spec_name", ["reference.toml", "paper.toml"])
@pytest.mark.parametrize("which", ["step", "init"])
def test_denominators_stay_normal_over_the_divisor_range(spec_name, which):
    st = Structure.from_spec(load_spec(SPECS / spec_name))
    fn = build_step(st) if which == "step" else build_init(st)
    port = len(fn.inputs) - 1
    params = fn.inputs[port]
    checked = {params.values[k] for k in divisor_parameters(fn, port)}
    checked |= {params.values[k] for k in contract.guard_indices([s.name for s in params.signals])}
    dens = parameter_denominators(fn, port)
    lo, hi = (mp.mpf(v) for v in contract.DIVISOR_RANGE)
    assert dens.outputs[0].size > 0 or which == "init"
    for sig, d in zip(dens.outputs[0].signals, dens.outputs[0].values, strict=True):
        free = sorted(d.free_symbols, key=str)
        assert set(free) <= checked, f"{sig.meaning}: {d} uses unchecked parameters"
        f = sp.lambdify(free, d, "mpmath")
        # products and sums of positive parameters and constants are monotone in each: corners suffice
        assert sp.simplify(d).is_positive is not False
        for corner in itertools.product((lo, hi), repeat=len(free)):
            v = f(*corner)
            assert FLT_MIN_NORMAL <= abs(v) <= FLT_MAX, f"{sig.meaning}: {d} = {v} at {corner}"


def test_a_raw_divisor_product_outside_the_range_would_be_caught():
    """The test above can fail: with the range widened to [2^-70, 2^70], B_i = 1/(gear I_m) leaves the
    float32 normal range (2^-140 < 2^-126)."""
    st = Structure.from_spec(load_spec(SPECS / "reference.toml"))
    dens = parameter_denominators(build_step(st), 3)
    lo, hi = mp.mpf(2) ** -70, mp.mpf(2) ** 70
    bad = []
    for d in dens.outputs[0].values:
        free = sorted(d.free_symbols, key=str)
        f = sp.lambdify(free, d, "mpmath")
        for corner in itertools.product((lo, hi), repeat=len(free)):
            if not FLT_MIN_NORMAL <= abs(f(*corner)) <= FLT_MAX:
                bad.append(d)
                break
    assert bad
