"""Generated code against the math: C (double, float) and NumPy vs the SymPy source vs a 50-digit oracle.

The oracle is :func:`mrm_codegen.backends.accuracy.mp_evaluate`: every IR assignment evaluated with
mpmath at 50 digits, independent of the printers. Each comparison uses

    |got − oracle| ≤ rtol·|oracle| + atol,  rtol = 4u,  atol = 2·ε(x)

where ε(x) is the first-order rounding-error bound of the same expressions at this very input
(:func:`mrm_codegen.backends.accuracy.error_bound`): the formula's conditioning at x times u, so an
ill-conditioned sample (a subtraction of nearly equal encoder angles, tan near the E9 clamp, a sgn
argument within rounding of 0) gets a wide tolerance and a well-conditioned one a tight one. Nothing
is loosened per test. Inputs are physical (:func:`~mrm_codegen.pipeline.inputs.physical_inputs`).
"""

from __future__ import annotations

import json
import re
import types

import numpy as np
import pytest
from hypothesis import HealthCheck, given
from hypothesis import strategies as hst
from hypothesis_budget import ci_examples
from tests_paths import ROOT

from mrm_codegen.backends import accuracy as acc
from mrm_codegen.backends.toolchain import GeneratedC, compile_shared
from mrm_codegen.pipeline.budgets import BUDGET_SAMPLES, BUDGET_SEED
from mrm_codegen.pipeline.build import build_functions
from mrm_codegen.pipeline.inputs import n_draws, physical_inputs, sample_inputs
from mrm_codegen.spec import load_spec
from mrm_codegen.symbolic.evaluate import Evaluator
from mrm_codegen.symbolic.parameters import param_values

pytestmark = [pytest.mark.compile]

GEN = ROOT / "generated"
STRICT = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Wpedantic", "-Werror"]


class Ctx(types.SimpleNamespace):
    pass


@pytest.fixture(scope="module")
def ctx(tmp_path_factory) -> Ctx:
    spec = load_spec(None)
    step, init, comps = build_functions(spec)
    fns = {f.name: f for f in (init, step, *comps)}
    # test_mutation_smoke's mutants (one throwaway library per literal of the step) get a cache of their own,
    # kept out of the shared one; the committed libraries below go to the shared cache like every other test's
    cache = tmp_path_factory.mktemp("cc")
    c = {}
    for prec, base, extra in (("double", "mrm_aci", []), ("single", "mrm_aci_f32", ["-Wdouble-promotion"])):
        src = {f"{base}.c": (GEN / "c" / f"{base}.c").read_text(), f"{base}.h": (GEN / "c" / f"{base}.h").read_text()}
        lib = compile_shared(src, base, flags=STRICT + extra)
        c[prec] = GeneratedC(lib, list(fns.values()), prec, "mrm_" if prec == "double" else "mrm_f32_")
    mod = types.ModuleType("mrm_aci_generated")
    np_path = GEN / "numpy" / "mrm_aci.py"
    exec(compile(np_path.read_text(), str(np_path), "exec"), mod.__dict__)
    manifest = json.loads((GEN / "manifest.json").read_text())
    return Ctx(spec=spec, fns=fns, c=c, np=mod, ev={n: Evaluator(f) for n, f in fns.items()}, cache=cache,
               manifest=manifest)


def _sample(ctx: Ctx, name: str, draws: list[float], joint: int) -> list[np.ndarray]:
    fn = ctx.fns[name]
    return [a[0] for a in physical_inputs(fn, ctx.spec, np.array([draws]), joint=joint)]


def _oracle(fn, inputs) -> list[np.ndarray]:
    return [np.array([float(v) for v in port]) for port in acc.mp_evaluate(fn, inputs)]


def _check(label: str, fn, got: list[np.ndarray], ref: list[np.ndarray], bound: list[np.ndarray], u: float) -> None:
    for port, g, r, b in zip(fn.outputs, got, ref, bound, strict=True):
        b = b.reshape(-1)
        assert np.all(np.isfinite(b)), f"{fn.name}.{port.name}: error bound not finite"
        tol = acc.tolerance(b, r, u)
        err = np.abs(np.asarray(g, dtype=np.float64).reshape(-1) - r)
        bad = np.flatnonzero(err > tol)
        if bad.size:
            k = bad[np.argmax(err[bad] / np.maximum(tol[bad], 1e-300))]
            pytest.fail(f"{label} {fn.name}.{port.name}[{port.signals[k].name}]: got {g[k]!r}, oracle {r[k]!r}, "
                        f"|err| = {err[k]:.3e} > tol = {tol[k]:.3e}")


NAMES = ["init", "step", "torque_estimate", "u1", "u2", "u3", "p_hat", "grad_sigma_c", "w_iv_update", "w_c_update",
         "w_a_update", "w_p_update"]
_SPEC = load_spec(None)
_STEP, _INIT, _COMPS = build_functions(_SPEC)
_SIZES = {f.name: n_draws(f) for f in (_STEP, _INIT, *_COMPS)}


def _draws(name: str):
    n = _SIZES[name]
    return hst.lists(hst.floats(0.0, 1.0), min_size=n, max_size=n)


def test_every_function_is_tested(ctx):
    assert sorted(NAMES) == sorted(ctx.fns)


@pytest.mark.parametrize("name", NAMES)
def test_double_c_numpy_sympy_against_oracle(ctx, name):
    fn = ctx.fns[name]

    # each example runs the function in C, NumPy, SymPy and 50-digit mpmath; the closure reads the module's ctx
    # (function_scoped_fixture) and a draw of the whole step's inputs is slow to generate (too_slow)
    @ci_examples(25 if name == "step" else 15,
                 suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
    @given(draws=_draws(name), joint=hst.integers(0, _SPEC.n - 1))
    def check(draws, joint):
        x = _sample(ctx, name, draws, joint)
        ref = _oracle(fn, x)
        _, bound = acc.error_bound(fn, [a[None] for a in x], acc.U_DOUBLE)
        bound = [b[0] for b in bound]
        _check("C double", fn, ctx.c["double"](name, *x), ref, bound, acc.U_DOUBLE)
        _check("NumPy", fn, [o for o in getattr(ctx.np, "mrm_" + name)(*x)], ref, bound, acc.U_DOUBLE)
        _check("SymPy Evaluator", fn, ctx.ev[name](*x), ref, bound, acc.U_DOUBLE)

    check()


@pytest.mark.parametrize("name", NAMES)
def test_single_c_against_oracle(ctx, name):
    """float32 C at float-rounded inputs vs the exact math at the double inputs; the bound includes the
    input rounding (u32·|x| per input) and float32 rounding of every operation and literal."""
    fn = ctx.fns[name]

    # as above: C float and mpmath per example, a closure over ctx, slow draws
    @ci_examples(15, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
    @given(draws=_draws(name), joint=hst.integers(0, _SPEC.n - 1))
    def check(draws, joint):
        x = _sample(ctx, name, draws, joint)
        ref = _oracle(fn, x)
        _, bound = acc.error_bound(fn, [a[None] for a in x], acc.U_SINGLE, input_rel=acc.U_SINGLE)
        _check("C float", fn, ctx.c["single"](name, *x), ref, [b[0] for b in bound], acc.U_SINGLE)

    check()


def test_float32_budget_in_manifest_holds_for_the_c_code(ctx):
    """The manifest's budgets cover the float32 C on the manifest's own samples (the same stream as
    pipeline.budgets.error_budgets): a bound over the contract covers them, and so does a sampled budget (the
    largest bound at exactly these points). The double C stands in for the exact value, within its
    own budget; no other allowance, since a budget claims to bound the error."""
    rng = np.random.default_rng(BUDGET_SEED)
    params = param_values(ctx.spec)
    for entry in ctx.manifest["functions"]:
        fn = ctx.fns[entry["name"]]
        draws = rng.random((BUDGET_SAMPLES, n_draws(fn)))  # same stream as pipeline.budgets.error_budgets
        x = sample_inputs(fn, ctx.spec, draws, params)
        got = ctx.c["single"](fn.name, *x)
        ref64 = ctx.c["double"](fn.name, *x)
        for k, port in enumerate(entry["outputs"]):
            b = [s["error_budget"] for s in port["signals"]]
            allowed = np.array([e.get("single_bound", e.get("single_sampled")) for e in b]) + np.array(
                [e.get("double_bound", e.get("double_sampled")) for e in b])
            err = np.max(np.abs(got[k].astype(np.float64) - ref64[k]), axis=0)
            assert np.all(err <= allowed), (entry["name"], port["name"], err[err > allowed], allowed[err > allowed])


def _step_body(text: str) -> tuple[int, int]:
    a = text.index("void mrm_step_eval(")
    return a, text.index("\n}\n", a)


def _literals(text: str) -> dict[str, int]:
    """Distinct non-zero literals of the step's code (comments blanked) → position of the first one."""
    a, b = _step_body(text)
    code = re.sub(r"/\*.*?\*/", lambda m: " " * len(m.group(0)), text[a:b], flags=re.S)
    found: dict[str, int] = {}
    for m in re.finditer(r"(?<![\w.])(\d+\.\d+(?:e[+-]?\d+)?)(?![\w.])", code):
        if float(m.group(1)) != 0.0 and m.group(1) not in found:
            found[m.group(1)] = a + m.start(1)
    return found


def test_mutation_smoke(ctx):
    """Perturbing any one literal of the generated step by a relative 1e-9 makes the oracle comparison
    fail on a fixed set of physical samples, while the unmutated code passes on the same samples."""
    fn = ctx.fns["step"]
    text = (GEN / "c" / "mrm_aci.c").read_text()
    header = (GEN / "c" / "mrm_aci.h").read_text()
    rng = np.random.default_rng(7)
    x = physical_inputs(fn, ctx.spec, rng.random((12, n_draws(fn))))
    # two more samples that exercise the run-time cap of the E9 clamp (c_F tau_clamp far above the spec
    # limit, torsion at ±10 mrad so the clamp is active), or its literals could not be detected
    names = {sig.name: (p, k) for p, port in enumerate(fn.inputs) for k, sig in enumerate(port.signals)}
    x = [np.concatenate([a, a[:2]]) for a in x]
    for b, sign in ((12, 1.0), (13, -1.0)):
        for j in range(ctx.spec.n):
            pp, kk = names[f"j{j + 1}_tau_clamp"]
            x[pp][b, kk] = 1e6
            pq, kq = names[f"j{j + 1}_q_link"]
            pt, kt = names[f"j{j + 1}_theta_motor"]
            x[pt][b, kt] = ctx.spec.model.gear[j] * (x[pq][b, kq] + sign * 0.01)
    nb = 14
    refs = [_oracle(fn, [a[b] for a in x]) for b in range(nb)]
    _, bounds = acc.error_bound(fn, x, acc.U_DOUBLE)

    def fails(src: str, tag: str) -> bool:
        lib = compile_shared({"mrm_aci.c": src, "mrm_aci.h": header}, f"mut_{tag}", flags=["-std=c99", "-O1"],
                             cache_dir=ctx.cache)
        got = GeneratedC(lib, [fn])("step", *x)
        for b in range(nb):
            for k in range(3):
                tol = acc.tolerance(bounds[k][b], refs[b][k], acc.U_DOUBLE)
                if np.any(np.abs(got[k][b] - refs[b][k]) > tol):
                    return True
        return False

    assert not fails(text, "none"), "unmutated code must pass"
    lits = _literals(text)
    assert "6.283185307179586" in lits  # 2*pi of the velocity filter (docs/plant.md §6)
    missed = []
    for k, (lit, pos) in enumerate(lits.items()):
        mutated = text[:pos] + repr(float(lit) * (1 + 1e-9)) + text[pos + len(lit):]
        if not fails(mutated, f"lit{k}"):
            missed.append(lit)
    assert not missed, f"mutations not detected: {missed}"
