"""The manifest's error budgets hold over the whole input contract: a hunt for the worst case.

For every output signal the manifest gives a ``*_bound`` (a signal that depends only on meas/ref
elements of the contract and on the parameters), Hypothesis searches the contract box for the largest
|generated C − exact| / budget (``target``), with the contract's edges (corners, zero, the clamp of
(13) at the largest angles) and the example of issue 9 as explicit examples. The C library of each
precision gets the inputs rounded to its type (``GeneratedC`` converts them, as a caller does) and
the spec's parameters rounded likewise; the exact value is the math at the unrounded inputs, at 50
digits (:func:`mrm_codegen.backends.accuracy.mp_evaluate`). Any error above the budget fails: the
budget claims to be a bound, so no tolerance is added.
"""

from __future__ import annotations

import itertools
import json
import math
from decimal import Decimal

import mpmath
import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, seed, target
from hypothesis import strategies as st
from hypothesis_budget import ci_examples
from tests_paths import ROOT

from mrm_codegen.backends import accuracy as acc
from mrm_codegen.backends import budget
from mrm_codegen.backends.toolchain import GeneratedC, compile_shared
from mrm_codegen.pipeline.build import build_functions
from mrm_codegen.pipeline.inputs import declared_inputs, n_draws, sample_inputs
from mrm_codegen.spec import load_spec
from mrm_codegen.symbolic.parameters import joint_param_values, param_values

pytestmark = [pytest.mark.compile]

GEN = ROOT / "generated"
SPEC = load_spec(None)
PARAMS = param_values(SPEC)
STEP, INIT, COMPS = build_functions(SPEC)
FNS = {f.name: f for f in (INIT, STEP, *COMPS)}
LIBS = {"double": ("mrm_aci", "mrm_"), "single": ("mrm_aci_f32", "mrm_f32_")}

#: issue 9: the float32 torque estimate erred by 0.035 Nm here, above the manifest's 0.029
ISSUE_MEAS = (-5.4266991814986092, -542.76924965563239, -1.9485937817875953)


def _bounded_signals() -> list[tuple[str, int, int]]:
    """(function, output port, signal) of every signal whose inputs the contract declares."""
    out = []
    for fn in FNS.values():
        decl = declared_inputs(fn, SPEC, PARAMS)
        for k, port in enumerate(fn.outputs):
            for j, expr in enumerate(port.values):
                if budget.dependencies(fn, expr) <= set(decl) and any(
                        decl[s].source == "contract" for s in budget.dependencies(fn, expr)):
                    out.append((fn.name, k, j))
    return out


BOUNDED = _bounded_signals()


@pytest.fixture(scope="module")
def ctx():
    libs = {}
    for prec, (base, prefix) in LIBS.items():
        src = {f"{base}{ext}": (GEN / "c" / f"{base}{ext}").read_text() for ext in (".c", ".h")}
        lib = compile_shared(src, base, flags=["-std=c99", "-O2"])
        libs[prec] = GeneratedC(lib, list(FNS.values()), prec, prefix)
    manifest = json.loads((GEN / "manifest.json").read_text())
    budgets = {(f["name"], k, j): s["error_budget"] for f in manifest["functions"]
               for k, port in enumerate(f["outputs"]) for j, s in enumerate(port["signals"])}
    # the other inputs of init/step (the state): any value, the bounded signals do not depend on it
    base = {name: [a[0] for a in sample_inputs(fn, SPEC, np.full((1, n_draws(fn)), 0.5), PARAMS)]
            for name, fn in FNS.items()}
    return {"libs": libs, "budgets": budgets, "base": base}


def _error(ctx, prec: str, name: str, k: int, j: int, x: list[np.ndarray]) -> float:
    got = ctx["libs"][prec](name, *x)[k][j]
    exact = acc.mp_evaluate(FNS[name], x)[k][j]
    with mpmath.workdps(50):  # not float(exact): its rounding (1/2 ulp) is comparable to a double budget
        return float(abs(mpmath.mpf(float(got)) - exact))


def _check(ctx, prec: str, key: tuple[str, int, int], x: list[np.ndarray]) -> None:
    name, k, j = key
    b = ctx["budgets"][key][f"{prec}_bound"]
    err = _error(ctx, prec, name, k, j, x)
    if b > 0:
        target(err / b, label=f"{prec} error / budget")
    signal = FNS[name].outputs[k].signals[j].name
    assert err <= b, (f"{prec} {name}.{signal}: |C - exact| = {err!r} > budget {b!r} at "
                      f"{[list(map(float, a)) for a in x if a.size < 40]}")


# ---------------------------------------------------------------------------------------------
# the torque estimate (13): the issue's function, hunted hardest

TE = FNS["torque_estimate"]
_JP = joint_param_values(SPEC, 0)
JPARAMS = np.array([SPEC.controller.sample_period if s.name == "T" else _JP[s.name] for s in TE.inputs[1].signals])
Q_MAX = 2 * math.pi
THETA_MAX = _JP["gear"] * (2 * math.pi + 1)
TAU_MAX = 2 * _JP["u_max"]
#: torsion at the edge of the clamp of (13) (tau_motor = 0): c_F e_F10 delta = atan(c_F tau_clamp)
DELTA_CLAMP = math.atan(_JP["c_F"] * _JP["tau_clamp"]) / (_JP["c_F"] * _JP["e_F10"])
GEAR = _JP["gear"]


def _theta(q: float, delta: float) -> float:
    return float(np.clip(GEAR * (q + delta), -THETA_MAX, THETA_MAX))


_EDGES = [(q, t, tau) for q in (-Q_MAX, Q_MAX) for t in (-THETA_MAX, THETA_MAX) for tau in (-TAU_MAX, TAU_MAX)]
_EDGES += [(0.0, 0.0, 0.0), (Q_MAX, 0.0, 0.0), (0.0, THETA_MAX, 0.0)]
_EDGES += [(q, _theta(q, s * DELTA_CLAMP * f), tau) for q in (-Q_MAX, Q_MAX) for s in (-1, 1)
           for f in (0.999, 1.0, 1.001) for tau in (0.0, TAU_MAX)]


@st.composite
def _meas(draw) -> tuple[float, float, float]:
    """(q_link, theta_motor, tau_motor) in the contract, often near the clamp edge of (13), where the
    stiffness (1 + tan^2) and the angles' rounding are largest."""
    q = draw(st.floats(-Q_MAX, Q_MAX))
    if draw(st.booleans()):
        theta = draw(st.floats(-THETA_MAX, THETA_MAX))
    else:
        theta = _theta(q, draw(st.floats(-1.2 * DELTA_CLAMP, 1.2 * DELTA_CLAMP)))
    tau = draw(st.one_of(st.floats(-TAU_MAX, TAU_MAX), st.sampled_from([0.0, 1e-30, -1e-7])))
    return q, theta, tau


def test_issue_example_is_in_the_contract():
    q, theta, tau = ISSUE_MEAS
    assert abs(q) <= Q_MAX and abs(theta) <= THETA_MAX and abs(tau) <= TAU_MAX


@pytest.mark.parametrize("prec", ["single", "double"])
def test_torque_estimate_worst_case_within_budget(ctx, prec):
    key = ("torque_estimate", 0, 0)

    # seeded, no example database: the targeted worst-case search is the same every run (a replayed example
    # would change what target() climbs from); the closure reads ctx (function_scoped_fixture)
    @seed(20240613)
    @ci_examples(400, database=None,
                 suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
    @given(m=_meas())
    @example(m=ISSUE_MEAS)
    def hunt(m):
        _check(ctx, prec, key, [np.array(m), JPARAMS])

    for e in _EDGES:
        hunt = example(m=e)(hunt)
    hunt()


# ---------------------------------------------------------------------------------------------
# every other bounded signal (init, step diagnostics, ...): its contract box, edges included


def _box(name: str, k: int, j: int) -> tuple[list[tuple[int, int]], np.ndarray, np.ndarray]:
    fn = FNS[name]
    decl = declared_inputs(fn, SPEC, PARAMS)
    where = {s: (p, i) for p, port in enumerate(fn.inputs) for i, s in enumerate(port.values)}
    dims = sorted((s for s in budget.dependencies(fn, fn.outputs[k].values[j]) if decl[s].source == "contract"),
                  key=str)
    return [where[s] for s in dims], np.array([decl[s].lo for s in dims]), np.array([decl[s].hi for s in dims])


def _clamp_torsion(signal: str) -> float:
    """Torsion at the clamp edge of (13) for the joint of a j<i>_ signal."""
    jp = joint_param_values(SPEC, int(signal[1:signal.index("_")]) - 1)
    return math.atan(jp["c_F"] * jp["tau_clamp"]) / (jp["c_F"] * jp["e_F10"])


@pytest.mark.parametrize("prec", ["single", "double"])
@pytest.mark.parametrize("key", [b for b in BOUNDED if b[0] != "torque_estimate"],
                         ids=lambda b: f"{b[0]}.{FNS[b[0]].outputs[b[1]].signals[b[2]].name}")
def test_bounded_signal_worst_case_within_budget(ctx, prec, key):
    pos, lo, hi = _box(*key)
    names = [FNS[key[0]].inputs[p].signals[i].name for p, i in pos]
    q = [n for n in names if n.endswith("_q_link")]
    t = [n for n in names if n.endswith("_theta_motor")]
    pair = (names.index(q[0]), names.index(t[0])) if q and t and q[0][:3] == t[0][:3] else None

    # seeded, no database, a closure over ctx: as in test_torque_estimate_worst_case_within_budget
    @seed(20240613)
    @ci_examples(40, database=None,
                 suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
    @given(f=st.lists(st.one_of(st.floats(0.0, 1.0), st.sampled_from([0.0, 0.5, 1.0])),
                      min_size=len(pos), max_size=len(pos)),
           clamp=st.one_of(st.none(), st.floats(-1.2, 1.2)))
    def hunt(f, clamp):
        v = lo + (hi - lo) * np.array(f)
        if pair is not None and clamp is not None:  # the torsion near the clamp edge of (13)
            iq, it = pair
            gear = hi[it] / (2 * math.pi + 1)
            v[it] = np.clip(gear * (v[iq] + clamp * _clamp_torsion(names[iq])), lo[it], hi[it])
        x = [a.copy() for a in ctx["base"][key[0]]]
        for (p, i), val in zip(pos, v, strict=True):
            x[p][i] = val
        _check(ctx, prec, key, x)

    for corner in itertools.product((0.0, 1.0), repeat=len(pos)):  # the contract's corners
        hunt = example(f=list(corner), clamp=None)(hunt)
    hunt = example(f=[0.5] * len(pos), clamp=None)(hunt)  # zero
    if pair is not None:
        for c in (-1.0, 1.0):
            hunt = example(f=[1.0] * len(pos), clamp=c)(hunt)
    hunt()


def test_a_bound_only_where_the_contract_declares_every_input(ctx):
    """``*_bound`` exactly for the signals that depend on nothing but contract inputs and parameters;
    every other signal's budget is ``*_sampled`` (an estimate at samples, never called a bound), and
    so is a summary that includes one."""
    manifest = json.loads((GEN / "manifest.json").read_text())
    assert "NOT a bound" in manifest["error_budget"]["method"]
    for f in manifest["functions"]:
        fn = FNS[f["name"]]
        decl = set(declared_inputs(fn, SPEC, PARAMS))
        for k, port in enumerate(f["outputs"]):
            kinds = set()
            for j, s in enumerate(port["signals"]):
                bounded = budget.dependencies(fn, fn.outputs[k].values[j]) <= decl
                kind = "bound" if bounded else "sampled"
                kinds.add(kind)
                assert {"double_" + kind, "single_" + kind} <= set(s["error_budget"]), (f["name"], s["name"])
            summary = manifest["error_budget"]["summary"].get(f["name"], {}).get(port["name"])
            if summary is not None:
                assert f"single_{'bound' if kinds == {'bound'} else 'sampled'}" in summary


@given(x=st.floats(min_value=1e-300, max_value=1e300))
@ci_examples(300, database=None)  # cheap examples; no database, as the searches above
def test_budgets_are_rounded_up_to_two_digits(x):
    """A bound rounded to two digits must not drop below the bound it rounds (``_sig2`` rounds to
    nearest, which can), and must be the smallest two-digit number that does not."""
    r = budget.round_up(x)
    assert r >= x
    digits, exponent = f"{r:.1e}".split("e")  # two significant digits exactly
    assert float(f"{digits}e{exponent}") == r
    step = Decimal(1).scaleb(int(exponent) - (2 if digits == "1.0" else 1))  # 1.0e5 - step = 9.9e4
    assert Decimal(x) > Decimal(f"{digits}e{exponent}") - step  # the next lower two-digit number is < x
