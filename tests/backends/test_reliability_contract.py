"""The input contract of the generated flat API, checked on the compiled library (ctypes, Hypothesis).

The contract (mrm_codegen/backends/contract.py, stated in the generated header and in
docs/reliability.md): in-range samples with the spec's parameters give MRM_OK, finite outputs and
state and |u| <= u_max over whole sequences; NaN/inf give ERR_INPUT / ERR_STATE / ERR_PARAMS with
the state held and u = 0; finite values beyond the range (huge ones included) give OK with the same
guarantees or ERR_RESULT with the state held; subnormal values are ordinary; parameters anywhere in
the spec validation's single-field bounds keep these rules.
"""

from __future__ import annotations

import ctypes
import json
import math
import os
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given
from hypothesis import strategies as st
from hypothesis_budget import ci_examples
from tests_paths import ROOT

from mrm_codegen.backends import contract
from mrm_codegen.backends.toolchain import compile_shared
from mrm_codegen.pipeline.build import build_functions
from mrm_codegen.spec import load_spec

pytestmark = [pytest.mark.compile]

GEN = Path(os.environ.get("MRM_FUZZ_GEN", ROOT / "generated" / "c"))
sys.path.insert(0, str(ROOT / "fuzz"))
from gen_tables import KIND, param_kind  # noqa: E402

OK, ERR_NULL, ERR_PARAMS, ERR_INPUT, ERR_STATE, ERR_RESULT = range(6)
FLT_MIN, FLT_MAX = 1.17549435e-38, 3.40282347e38
# each example runs many calls of the compiled flat API; the long float lists are slow to draw (too_slow)
SETTINGS = ci_examples(60, suppress_health_check=[HealthCheck.too_slow])


class Lib:
    """The flat API of one precision, on NumPy arrays."""

    def __init__(self, precision: str) -> None:
        base, self.p = ("mrm_aci", "mrm_") if precision == "double" else ("mrm_aci_f32", "mrm_f32_")
        sources = {f"{base}{ext}": (GEN / f"{base}{ext}").read_text() for ext in (".c", ".h")}
        self.lib = ctypes.CDLL(str(compile_shared(sources, base, flags=["-std=c99", "-O2"])))
        self.t = np.float64 if precision == "double" else np.float32
        self.precision = precision
        step, init, comps = build_functions(load_spec(None))
        self.step_fn, self.comps = step, {c.name: c for c in comps}
        self.names = [s.name for s in step.port("params").signals]
        self.out_names = [s.name for s in step.port("u").signals] + [s.name for s in step.port("diag").signals]
        self.n = step.port("u").size
        self.sizes = {p.name: p.size for p in step.inputs}
        self.n_out = len(self.out_names)
        self.defaults = self.default_params()
        self.idx = {n: k for k, n in enumerate(self.names)}

    def _f(self, name: str):
        return getattr(self.lib, self.p + name)

    @staticmethod
    def ptr(a: np.ndarray | None):
        return None if a is None else a.ctypes.data_as(ctypes.c_void_p)

    def default_params(self) -> np.ndarray:
        p = np.zeros(self.sizes["params"], self.t)
        self._f("default_params")(self.ptr(p))
        return p

    def check(self, params: np.ndarray) -> int:
        return self._f("check_params")(self.ptr(params))

    def init(self, params, meas, ref, state) -> int:
        return self._f("aci_init")(*map(self.ptr, (params, meas, ref, state)))

    def step(self, params, state, meas, ref, out) -> int:
        return self._f("aci_step")(*map(self.ptr, (params, state, meas, ref, out)))

    def bounds(self, port: str, params: np.ndarray | None = None) -> np.ndarray:
        values = (self.defaults if params is None else params).astype(float)
        return np.array(contract.bounds(self.names, list(values), port, self.n))

    def vec(self, x) -> np.ndarray:
        return np.ascontiguousarray(np.asarray(x, dtype=np.float64).astype(self.t))

    def u_max(self, params: np.ndarray) -> np.ndarray:
        return np.array([params[self.idx[f"j{i + 1}_u_max"]] for i in range(self.n)])

    def check_ok(self, params: np.ndarray, state: np.ndarray, out: np.ndarray) -> None:
        """The guarantees of an MRM_OK step."""
        assert np.all(np.isfinite(out)) and np.all(np.isfinite(state))
        umax = self.u_max(params)
        u = out[:self.n]
        assert np.all(np.abs(u) <= umax)
        unsat = np.array([out[self.out_names.index(f"j{i + 1}_u_unsat")] for i in range(self.n)])
        assert np.array_equal(u, np.minimum(umax, np.maximum(unsat, -umax)))  # u is the saturation (71)


@pytest.fixture(scope="module", params=["double", "single"])
def lib(request) -> Lib:
    return Lib(request.param)


class Run:
    """init then steps with the contract's expectations; the state is carried across calls."""

    def __init__(self, lib: Lib, params: np.ndarray | None = None) -> None:
        self.lib = lib
        self.params = lib.defaults.copy() if params is None else params
        self.state = np.zeros(lib.sizes["state"], lib.t)
        self.out = np.zeros(lib.n_out, lib.t)

    def init(self, meas, ref) -> int:
        return self.lib.init(self.params, self.lib.vec(meas), self.lib.vec(ref), self.state)

    def step(self, meas, ref) -> int:
        self.out[:] = 7
        return self.lib.step(self.params, self.state, self.lib.vec(meas), self.lib.vec(ref), self.out)

    def rejected(self, status: int, before: np.ndarray) -> None:
        assert np.array_equal(self.state, before, equal_nan=True), f"status {status} changed the state"
        assert np.all(self.out == 0), f"status {status} did not zero out"


def in_range_samples(lib: Lib, rng: np.random.Generator, n: int, params: np.ndarray | None = None,
                     smooth: bool = False) -> list[tuple[np.ndarray, np.ndarray]]:
    """n (meas, ref) samples in the physical range: uniform, or a random walk (smooth)."""
    top = float(np.finfo(lib.t).max) / 2  # a bound scaled by a huge parameter: finite in this precision
    bm, br = np.minimum(lib.bounds("meas", params), top), np.minimum(lib.bounds("ref", params), top)
    out = []
    m, r = rng.uniform(-bm, bm), rng.uniform(-br, br)
    for _ in range(n):
        if smooth:
            m = np.clip(m + rng.uniform(-0.02 * bm, 0.02 * bm), -bm, bm)
            r = np.clip(r + rng.uniform(-0.02 * br, 0.02 * br), -br, br)
        else:
            m, r = rng.uniform(-bm, bm), rng.uniform(-br, br)
        out.append((m.copy(), r.copy()))
    return out


# ---------------------------------------------------------------------------------------------
# the header states the contract


@pytest.mark.parametrize("base", ["mrm_aci", "mrm_aci_f32"])
def test_header_states_the_contract(base):
    text = (GEN / f"{base}.h").read_text()
    assert "Input contract" in text
    for r in contract.INPUTS:
        assert f"{r.port}.{r.field}" in text and r.range_text in text
    for g in contract.GUARD_PARAMS:
        assert g in text.split("Input contract", 1)[1].split("*/", 1)[0]


# ---------------------------------------------------------------------------------------------
# in range: MRM_OK, finite, saturated


@SETTINGS
@given(head=st.lists(st.lists(st.floats(-1.0, 1.0, allow_subnormal=True), min_size=12, max_size=12),
                     min_size=1, max_size=40),
       seed=st.integers(0, 2**32 - 1), smooth=st.booleans(), tail=st.integers(0, 600))
def test_in_range_sequences_are_ok_finite_and_saturated(lib, head, seed, smooth, tail):
    """Hypothesis draws the first samples (shrinkable, subnormals allowed), a seeded tail follows."""
    bm, br = lib.bounds("meas"), lib.bounds("ref")
    nm = len(bm)
    samples = [(np.array(h[:nm]) * bm, np.array(h[nm:]) * br) for h in head]
    samples += in_range_samples(lib, np.random.default_rng(seed), tail, smooth=smooth)
    run = Run(lib)
    assert run.init(*samples[0]) == OK
    assert np.all(np.isfinite(run.state))
    for k, (m, r) in enumerate(samples):
        status = run.step(m, r)
        assert status == OK, f"step {k}: status {status} for the in-range sample {m}, {r}"
        lib.check_ok(run.params, run.state, run.out)


def test_long_in_range_run(lib):
    """10^4 steps of each kind of in-range sequence (the fuzz driver runs 10^5 under sanitizers)."""
    for smooth in (False, True):
        samples = in_range_samples(lib, np.random.default_rng(12 + smooth), 10_000, smooth=smooth)
        run = Run(lib)
        assert run.init(*samples[0]) == OK
        statuses = [run.step(m, r) for m, r in samples]
        assert set(statuses) == {OK}
        lib.check_ok(run.params, run.state, run.out)


# ---------------------------------------------------------------------------------------------
# outside the range


def _history(lib: Lib, seed: int, k: int) -> tuple[Run, list]:
    samples = in_range_samples(lib, np.random.default_rng(seed), k + 1)
    run = Run(lib)
    assert run.init(*samples[0]) == OK
    for m, r in samples[:k]:
        assert run.step(m, r) == OK
    return run, samples


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(0, 30), where=st.integers(0, 11),
       value=st.sampled_from([math.nan, math.inf, -math.inf]), resume=st.integers(1, 20))
def test_non_finite_sample_is_rejected_and_the_state_held(lib, seed, k, where, value, resume):
    """ERR_INPUT, state bitwise unchanged, u = 0; the controller then continues exactly as if the
    rejected sample had never arrived (held state, no hidden side effect)."""
    run, samples = _history(lib, seed, k)
    twin = Run(lib)
    twin.state = run.state.copy()
    m, r = samples[k]
    m, r = m.copy(), r.copy()
    (m if where < len(m) else r)[where % len(m)] = value
    before = run.state.copy()
    status = run.step(m, r)
    assert status == ERR_INPUT
    run.rejected(status, before)
    for m2, r2 in in_range_samples(lib, np.random.default_rng(seed + 1), resume):
        assert run.step(m2, r2) == OK and twin.step(m2, r2) == OK
        assert np.array_equal(run.state, twin.state) and np.array_equal(run.out, twin.out)


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(0, 10), where=st.integers(0, 61),
       value=st.sampled_from([math.nan, math.inf, -math.inf]))
def test_non_finite_state_is_rejected_and_held(lib, seed, k, where, value):
    run, samples = _history(lib, seed, k)
    run.state[where] = value
    before = run.state.copy()
    status = run.step(*samples[k])
    assert status == ERR_STATE
    run.rejected(status, before)


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(0, 10), where=st.integers(0, 11),
       frac=st.floats(0.0, 1.0), negative=st.booleans(), steps=st.integers(1, 20))
def test_finite_values_beyond_the_range_keep_the_guards(lib, seed, k, where, frac, negative, steps):
    """From 10 x the bound up to the largest finite value: OK with the guarantees, or ERR_RESULT with
    the state held; then in-range samples again: the same rule (the state stays finite)."""
    run, samples = _history(lib, seed, k)
    m, r = samples[k]
    m, r = m.copy(), r.copy()
    b = np.concatenate([lib.bounds("meas"), lib.bounds("ref")])[where]
    top = math.log10(float(np.finfo(lib.t).max))
    x = 10.0 ** min(math.log10(10 * b) + frac * (top - math.log10(10 * b)), top - 1e-6)
    x *= -1 if negative else 1
    (m if where < len(m) else r)[where % len(m)] = x
    for mm, rr in [(m, r), *in_range_samples(lib, np.random.default_rng(seed + 7), steps)]:
        before = run.state.copy()
        status = run.step(mm, rr)
        assert status in (OK, ERR_RESULT)
        if status == OK:
            lib.check_ok(run.params, run.state, run.out)
        else:
            run.rejected(status, before)
        assert np.all(np.isfinite(run.state))


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(0, 10), where=st.integers(0, 11),
       shift=st.integers(1, 22), negative=st.booleans())
def test_subnormal_values_are_ordinary(lib, seed, k, where, shift, negative):
    run, samples = _history(lib, seed, k)
    m, r = samples[k]
    m, r = m.copy(), r.copy()
    tiny = math.ldexp(float(np.finfo(lib.t).tiny), -shift) * (-1 if negative else 1)
    assert 0 < abs(lib.t(tiny)) < np.finfo(lib.t).tiny  # a subnormal of this precision
    (m if where < len(m) else r)[where % len(m)] = tiny
    assert run.step(m, r) == OK
    lib.check_ok(run.params, run.state, run.out)


def test_null_pointers_hold_the_state(lib):
    run, samples = _history(lib, 3, 5)
    m, r = (lib.vec(x) for x in samples[5])
    before = run.state.copy()
    for args in ((None, run.state, m, r, run.out), (run.params, None, m, r, run.out),
                 (run.params, run.state, None, r, run.out), (run.params, run.state, m, None, run.out)):
        run.out[:] = 7
        assert lib.step(*args) == ERR_NULL
        run.rejected(ERR_NULL, before)
    assert lib.step(run.params, run.state, m, r, None) == ERR_NULL
    assert np.array_equal(run.state, before)


# ---------------------------------------------------------------------------------------------
# parameters


@pytest.mark.parametrize("name", contract.GUARD_PARAMS)
@pytest.mark.parametrize("value", [0.0, -0.0, -1.0, -FLT_MIN])
def test_guard_parameters_must_be_positive(lib, name, value):
    """u_max bounds |u| (71) and tau_clamp sets the clamp of (13): a value <= 0 is ERR_PARAMS (with
    u_max = -1 the saturation would command u = -1 Nm at rest)."""
    for joint in range(lib.n):
        run, samples = _history(lib, 4, 3)
        run.params[lib.idx[f"j{joint + 1}_{name}"]] = value
        assert lib.check(run.params) == ERR_PARAMS
        before = run.state.copy()
        status = run.step(*samples[3])
        assert status == ERR_PARAMS
        run.rejected(status, before)
        state = np.full(lib.sizes["state"], 5, lib.t)
        assert lib.init(run.params, lib.vec(samples[0][0]), lib.vec(samples[0][1]), state) == ERR_PARAMS
        assert np.all(state == 5)


def test_manifest_divisor_list_is_what_check_params_enforces(lib):
    """manifest.json's divisor_params is exactly the set the compiled check_params rejects: every params
    element pushed just outside the range, one at a time (2^-41 and 2^41 are exact in float32)."""
    manifest = json.loads((GEN.parent / "manifest.json").read_text(encoding="utf-8"))["c"]
    lo, hi = contract.DIVISOR_RANGE
    rejected = set()
    for k, name in enumerate(lib.names):
        for bad in (lo / 2, hi * 2):
            params = lib.defaults.copy()
            params[k] = bad
            if lib.check(params) == ERR_PARAMS:
                rejected.add(name)
    assert sorted(rejected, key=lib.names.index) == manifest["divisor_params"]
    assert set(manifest["divisor_params_why"]) == rejected
    assert manifest["divisor_params_range"] == [lo, hi]


def _divisor_names() -> set[str]:
    """Divisor and guard parameters: check_params holds them to contract.DIVISOR_RANGE."""
    step, init, _ = build_functions(load_spec(None))
    return {cp.name for cp in contract.checked_params(step, init)}


DIVISORS = _divisor_names()


def _bound_values(kind: int, name: str = "") -> list[float]:
    if name in DIVISORS:
        return list(contract.DIVISOR_RANGE)
    if kind == KIND["pos"]:
        return [FLT_MIN, FLT_MAX]
    if kind == KIND["nonneg"]:
        return [0.0, FLT_MIN, FLT_MAX]
    return [-FLT_MAX, -FLT_MIN, 0.0, FLT_MIN, FLT_MAX]


@SETTINGS
@given(data=st.data(), seed=st.integers(0, 2**32 - 1), steps=st.integers(1, 30))
def test_parameters_at_their_validated_bounds(lib, data, seed, steps):
    """Up to 3 parameters at their bounds (divisors and guards: contract.DIVISOR_RANGE; the others: the
    spec validation's single-field bounds, float32 range and sign class):
    check_params accepts them, and every step is OK with the guarantees or ERR_RESULT with the state
    held; the state never becomes non-finite."""
    params = lib.defaults.copy()
    picks = data.draw(st.lists(st.integers(0, len(lib.names) - 1), min_size=1, max_size=3, unique=True))
    for k in picks:
        params[k] = data.draw(st.sampled_from(_bound_values(param_kind(lib.names[k]), lib.names[k])))
    assert lib.check(params) == OK
    samples = in_range_samples(lib, np.random.default_rng(seed), steps + 1, params=params)
    run = Run(lib, params)
    state0 = run.state.copy()
    status = run.init(*samples[0])
    assert status in (OK, ERR_RESULT)
    if status != OK:  # held; go on from the spec's initial state (the step's rules still apply)
        assert np.array_equal(run.state, state0)
        assert lib.init(lib.defaults, lib.vec(samples[0][0]), lib.vec(samples[0][1]), run.state) == OK
    for m, r in samples[1:]:
        before = run.state.copy()
        status = run.step(m, r)
        assert status in (OK, ERR_RESULT)
        if status == OK:
            lib.check_ok(run.params, run.state, run.out)
        else:
            run.rejected(status, before)


# ---------------------------------------------------------------------------------------------
# fixed finding (docs/reliability.md): float32 tan clamp of (13)


def _torque_estimate(lib: Lib, theta: float, c_F: float, tau_clamp: float) -> float:
    jp_names = [s.name for s in lib.comps["torque_estimate"].inputs[1].signals]
    jp = lib.vec([lib.defaults[lib.idx["T" if n == "T" else f"j1_{n}"]] for n in jp_names])
    jp[jp_names.index("c_F")] = c_F
    jp[jp_names.index("tau_clamp")] = tau_clamp
    meas = lib.vec([0.0, theta, 0.0])
    out = np.zeros(1, lib.t)
    getattr(lib.lib, lib.p + "torque_estimate_eval")(lib.ptr(meas), lib.ptr(jp), lib.ptr(out))
    return float(out[0])


@pytest.mark.parametrize("product", [6e2, 1e4, 1e6])
def test_torque_estimate_clamp_keeps_its_sign(lib, product):
    """Large positive torsion: tau_F_hat is clamped near +tau_clamp (c_F = 20 as in the spec)."""
    tau = _torque_estimate(lib, 1e3, 20.0, product / 20.0)
    assert 0 < tau <= 2 * product / 20.0


def test_torque_estimate_clamp_sign_float32_large_product():
    """Fixed finding: atanf(c_F tau_clamp) used to round up to fl(pi/2) > pi/2 for products above ~4e7
    and the clamped tan flipped sign; the limit is now capped at pi/2 - 2^-13 (E9)."""
    lib = Lib("single")
    tau = _torque_estimate(lib, 1e3, 20.0, 1e8 / 20.0)
    assert tau > 0


# ---------------------------------------------------------------------------------------------
# fixed finding (docs/reliability.md): check_params was weaker than the parameter-only divisors

FE_DIVBYZERO, FE_ALL_EXCEPT = 0x04, 0x3D  # x86-64 glibc <fenv.h>


def _raises_divbyzero(lib: Lib, params: np.ndarray) -> tuple[int, bool]:
    libm = ctypes.CDLL("libm.so.6")
    run = Run(lib, params)
    m, r = lib.vec(np.zeros(lib.sizes["meas"])), lib.vec(np.zeros(lib.sizes["ref"]))
    libm.feclearexcept(FE_ALL_EXCEPT)
    status = run.init(m, r)
    if status == OK:
        status = run.step(m, r)
    return status, bool(libm.fetestexcept(FE_DIVBYZERO))


@pytest.mark.skipif(sys.platform != "linux" or os.uname().machine != "x86_64", reason="x86-64 glibc fenv values")
def test_spec_parameters_raise_no_division_by_zero(lib):
    """The spec's parameters never raise the divide-by-zero flag, and the flag does work (log(0) sets it)."""
    status, raised = _raises_divbyzero(lib, lib.defaults.copy())
    assert status == OK and not raised
    libm = ctypes.CDLL("libm.so.6")
    libm.log.restype, libm.log.argtypes = ctypes.c_double, [ctypes.c_double]
    libm.feclearexcept(FE_ALL_EXCEPT)
    assert libm.log(0.0) == -math.inf
    assert libm.fetestexcept(FE_DIVBYZERO)


@pytest.mark.skipif(sys.platform != "linux" or os.uname().machine != "x86_64", reason="x86-64 glibc fenv values")
def test_check_params_rejects_underflowing_divisors(lib):
    """Fixed finding: check_params accepted gear = I_m = huge (each > 0, finite) and 1/B_i with
    B_i = (1/gear)(1/I_m) underflowed to 0 divided by zero; divisors must now lie in [2^-40, 2^40]."""
    params = lib.defaults.copy()
    big = 3.4e38 if lib.precision == "single" else 1e200
    for joint in range(lib.n):
        params[lib.idx[f"j{joint + 1}_gear"]] = big
        params[lib.idx[f"j{joint + 1}_motor_inertia"]] = big
    status, raised = _raises_divbyzero(lib, params)
    assert status == ERR_PARAMS or not raised, f"status {status}, FE_DIVBYZERO raised"
