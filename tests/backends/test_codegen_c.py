"""The committed generated C: strict compilation (gcc, clang), C99/math.h hygiene, the flat API's status
codes and guards, the CasADi ABI (loaded by CasADi itself), the build files and the example program."""

from __future__ import annotations

import ctypes
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from tests_paths import ROOT

from mrm_codegen.backends.c import emit_c_core
from mrm_codegen.backends.toolchain import GeneratedC, compile_shared
from mrm_codegen.pipeline.inputs import n_draws, physical_inputs, sample_inputs
from mrm_codegen.spec import load_spec
from mrm_codegen.symbolic.parameters import param_values

pytestmark = [pytest.mark.compile]

CDIR = ROOT / "generated" / "c"
WARN = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror"]
LIBS = {"double": ("mrm_aci", "mrm_", []), "single": ("mrm_aci_f32", "mrm_f32_", ["-Wdouble-promotion"])}
COMPILERS = ["gcc"] + (["clang"] if shutil.which("clang") else [])


@pytest.fixture(scope="module")
def fns(reference_functions):
    return reference_functions  # tests/conftest.py


def _sources(base: str) -> dict[str, str]:
    return {f"{base}.c": (CDIR / f"{base}.c").read_text(), f"{base}.h": (CDIR / f"{base}.h").read_text()}


@pytest.mark.parametrize("cc", COMPILERS)
@pytest.mark.parametrize("prec", ["double", "single"])
@pytest.mark.parametrize("opt", ["-O0", "-O2"])
def test_compiles_strict(cc, prec, opt, tmp_path):
    base, _, extra = LIBS[prec]
    cmd = [cc, *WARN, *extra, opt, "-c", str(CDIR / f"{base}.c"), "-o", str(tmp_path / "x.o")]
    res = subprocess.run(cmd, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr


@pytest.mark.parametrize("cc", COMPILERS)
def test_header_is_cxx_and_c_clean(cc, tmp_path):
    """Both headers in one translation unit (no clashing names), pedantic C99."""
    src = tmp_path / "both.c"
    src.write_text('#include "mrm_aci.h"\n#include "mrm_aci_f32.h"\nint main(void) { mrm_params p; '
                   "mrm_f32_params q; mrm_default_params(&p); mrm_f32_default_params(&q); return 0; }\n")
    res = subprocess.run([cc, *WARN, "-Wdouble-promotion", f"-I{CDIR}", "-c", str(src), "-o", str(tmp_path / "b.o")],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr


def _functions(code: str) -> dict[str, str]:
    """Top-level function definitions of a generated source (comments removed): name -> text."""
    return {re.search(r"(\w+)\(", m.group(1)).group(1): m.group(0)
            for m in re.finditer(r"^([^\s{}#][^\n]*\))\n\{\n.*?^\}\n", code, flags=re.M | re.S)}


@pytest.mark.parametrize("prec", ["double", "single"])
def test_c99_hygiene(prec, fns):
    base, prefix, _ = LIBS[prec]
    for name in (f"{base}.c", f"{base}.h"):
        text = (CDIR / name).read_text()
        includes = re.findall(r"#include\s*[<\"]([^>\"]+)[>\"]", text)
        # stdint.h: the fixed-width word of the prepared step's params checksum (uint64_t / uint32_t)
        assert set(includes) <= {"math.h", "stdint.h", f"{base}.h"}, includes
        code = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
        for banned in ("malloc", "calloc", "free(", "alloca", "pow(", "powf(", "M_PI", "printf", "goto"):
            assert banned not in code, (name, banned)
        # file-scope statics are const (no mutable globals)
        for line in code.splitlines():
            if line.startswith("static ") and "(" not in line.split("=")[0]:
                assert line.startswith("static const "), line
        assert text.isascii()
    if prec == "single":
        code = re.sub(r"/\*.*?\*/", "", (CDIR / f"{base}.c").read_text(), flags=re.S)
        # double only at the CasADi boundary (casadi_real = double): the entries, their conversions and sizes
        boundary = {f"{prefix}{n}{tail}" for n in fns for tail in ("", "_work", "_work_bytes")}
        boundary |= {f"{prefix}narrow", f"{prefix}widen"}
        funcs = _functions(code)
        assert {f"{prefix}{n}" for n in fns} <= set(funcs)
        assert sorted(n for n, text in funcs.items() if "double" in text and n not in boundary) == []
        rest = code
        for text in funcs.values():
            rest = rest.replace(text, "")
        assert "double" not in rest
        lits = re.findall(r"(?<![\w.])\d+\.\d*(?:e[+-]?\d+)?F?", code)
        assert all(x.endswith("F") for x in lits), [x for x in lits if not x.endswith("F")][:5]


@pytest.mark.parametrize("prec", ["double", "single"])
def test_exported_symbols_are_prefixed(prec, tmp_path):
    base, prefix, extra = LIBS[prec]
    obj = tmp_path / "x.o"
    subprocess.run(["gcc", *WARN, *extra, "-O2", "-c", str(CDIR / f"{base}.c"), "-o", str(obj)], check=True)
    out = subprocess.run(["nm", "-g", "--defined-only", str(obj)], capture_output=True, text=True, check=True)
    names = [ln.split()[-1] for ln in out.stdout.splitlines() if ln.strip()]
    assert names and all(n.startswith(prefix) for n in names), [n for n in names if not n.startswith(prefix)]
    if prec == "double":
        assert not any(n.startswith("mrm_f32_") for n in names)


def test_equation_comment_on_every_assignment():
    text = (CDIR / "mrm_aci.c").read_text()
    lines = [ln for ln in text.splitlines() if re.match(r"\s+const double (?!\w+ = \w+\[\d+\];)", ln)]
    assert len(lines) > 300
    cited = [ln for ln in lines if re.search(r"/\* (\(\d+\)|docs/\w+\.md (sec\. )?[\w.]+|I2)", ln)]
    assert len(cited) == len(lines), [ln for ln in lines if ln not in cited][:3]


def test_no_duplicated_transcendental_calls(fns):
    """The exp(a)**2 -> exp(2a) trap and friends: the C calls exp/tan/atan exactly as often as the IR
    has distinct calls (the Gaussian of the basis and of its derivative evaluated once)."""
    import sympy as sp

    text = re.sub(r"/\*.*?\*/", "", (CDIR / "mrm_aci.c").read_text(), flags=re.S)
    a = text.index("void mrm_step_eval(")
    body = text[a:text.index("\n}\n", a)]
    ir_calls: dict[str, set] = {}
    for asg in fns["step"].body:
        for node in sp.preorder_traversal(asg.expr):
            if type(node).__name__ in ("exp", "tan", "atan"):
                ir_calls.setdefault(type(node).__name__, set()).add(node)
    for name, calls in ir_calls.items():
        assert len(re.findall(rf"\b{name}\(", body)) == len(calls), name
    # per joint: 9 identifier and 9 critic Gaussians, Stribeck (16) and wave generator (11)
    assert len(ir_calls["exp"]) == 2 * (9 + 9 + 1 + 1)


# ---------------------------------------------------------------------------------------------
# flat API


class Flat:
    def __init__(self, lib_path: Path, prec: str, fns) -> None:
        base, prefix, _ = LIBS[prec]
        self.lib = ctypes.CDLL(str(lib_path))
        self.t = np.float64 if prec == "double" else np.float32
        self.c = ctypes.c_double if prec == "double" else ctypes.c_float
        self.p = prefix
        self.sizes = {k: fns["step"].inputs[i].size for i, k in enumerate(("state", "meas", "ref", "params"))}
        self.n_out = fns["step"].port("u").size + fns["step"].port("diag").size
        self.gen = GeneratedC(lib_path, list(fns.values()), prec, prefix)

    def ptr(self, a):
        return None if a is None else a.ctypes.data_as(ctypes.POINTER(self.c))

    def default_params(self) -> np.ndarray:
        p = np.zeros(self.sizes["params"], self.t)
        getattr(self.lib, self.p + "default_params")(self.ptr(p))
        return p

    def init(self, params, meas, ref, state) -> int:
        return getattr(self.lib, self.p + "aci_init")(*map(self.ptr, (params, meas, ref, state)))

    def step(self, params, state, meas, ref, out) -> int:
        return getattr(self.lib, self.p + "aci_step")(*map(self.ptr, (params, state, meas, ref, out)))


@pytest.fixture(scope="module", params=["double", "single"])
def flat(request, fns):
    base, _, extra = LIBS[request.param]
    lib = compile_shared(_sources(base), base, flags=[*WARN, *extra, "-O2"])
    return Flat(lib, request.param, fns)


def _physical(flat: Flat, fns, seed: int = 3):
    rng = np.random.default_rng(seed)
    x = physical_inputs(fns["step"], load_spec(None), rng.random((1, n_draws(fns["step"]))))
    state, meas, ref, _ = (np.ascontiguousarray(a[0], dtype=flat.t) for a in x)
    return state, meas, ref


def test_default_params_are_the_spec_values(flat):
    expected = np.array(param_values(load_spec(None)), dtype=flat.t)  # float: rounded once, like the literals
    assert np.array_equal(flat.default_params(), expected)


def test_step_ok_equals_eval_and_advances_state(flat, fns):
    params = flat.default_params()
    state, meas, ref = _physical(flat, fns)
    out = np.zeros(flat.n_out, flat.t)
    s0 = state.copy()
    assert flat.step(params, state, meas, ref, out) == 0
    u, nxt, diag = flat.gen("step", s0, meas, ref, params)
    assert np.array_equal(out, np.concatenate([u, diag]))
    assert np.array_equal(state, nxt)


def test_emit_c_core_outputs_may_alias_inputs(fns):
    """emit_c_core's default (alias_safe): all values before the first store, so out may be in (the
    plant's rk4(x, u, ..., x)); the library's _eval stores early and must not be called in place."""
    fn = fns["step"]
    lib = compile_shared({"s.c": emit_c_core(fn, "core_step")}, "core_step", flags=[*WARN, "-O2"])
    gen = GeneratedC(lib, [fn], prefix="core_", suffix="")
    x = [np.ascontiguousarray(a[0]) for a in physical_inputs(fn, load_spec(None),
                                                                 np.random.default_rng(5).random((1, 227)))]
    u, nxt, diag = gen("step", *x)
    D = ctypes.POINTER(ctypes.c_double)
    s = x[0].copy()
    u2, d2 = np.zeros_like(u), np.zeros_like(diag)
    gen.lib.core_step(*[a.ctypes.data_as(D) for a in (s, x[1], x[2], x[3], u2, s, d2)])
    assert np.array_equal(s, nxt) and np.array_equal(u2, u) and np.array_equal(d2, diag)


@pytest.mark.parametrize("where,value,status", [
    ("meas", np.nan, 3), ("meas", np.inf, 3), ("ref", -np.inf, 3), ("ref", np.nan, 3),
    ("state", np.nan, 4), ("params", np.nan, 2), ("params", np.inf, 2),
])
def test_non_finite_inputs_hold_state_and_zero_u(flat, fns, where, value, status):
    params = flat.default_params()
    state, meas, ref = _physical(flat, fns)
    arrays = {"params": params, "state": state, "meas": meas, "ref": ref}
    rng = np.random.default_rng(abs(hash(where)) % 1000)
    arrays[where][rng.integers(arrays[where].size)] = value
    before = state.copy()
    out = np.full(flat.n_out, 7.0, flat.t)
    assert flat.step(params, state, meas, ref, out) == status
    assert np.array_equal(state, before, equal_nan=True)
    assert np.all(out == 0)


@pytest.mark.parametrize("name", ["T", "j1_gear", "j2_R", "j1_critic_width", "j2_id_scale_4", "j1_W_bar"])
@pytest.mark.parametrize("value", [0.0, -1.0])
def test_divisor_parameters_must_be_positive(flat, fns, name, value):
    params = flat.default_params()
    k = [s.name for s in fns["step"].port("params").signals].index(name)
    params[k] = value
    state, meas, ref = _physical(flat, fns)
    before = state.copy()
    out = np.ones(flat.n_out, flat.t)
    assert flat.step(params, state, meas, ref, out) == 2
    assert getattr(flat.lib, flat.p + "check_params")(flat.ptr(params)) == 2
    assert np.array_equal(state, before) and np.all(out == 0)


def test_null_pointers(flat, fns):
    params = flat.default_params()
    state, meas, ref = _physical(flat, fns)
    out = np.ones(flat.n_out, flat.t)
    assert flat.step(params, state, None, ref, out) == 1
    assert np.all(out == 0)
    assert flat.step(params, state, meas, ref, None) == 1
    assert flat.init(params, meas, ref, None) == 1


def test_overflowing_result_is_reported(flat, fns):
    params = flat.default_params()
    state, meas, ref = _physical(flat, fns)
    names = [s.name for s in fns["step"].port("state").signals]
    big = np.finfo(flat.t).max / 4
    state[names.index("j1_xi_lin")] = big  # finite, but the next RISE integral overflows
    state[names.index("j1_xhat_iv")] = -big
    before = state.copy()
    out = np.ones(flat.n_out, flat.t)
    assert flat.step(params, state, meas, ref, out) == 5
    assert np.array_equal(state, before) and np.all(out == 0)


def test_init_then_steps_follow_eval(flat, fns):
    params = flat.default_params()
    _, meas, ref = _physical(flat, fns)
    state = np.zeros(flat.sizes["state"], flat.t)
    assert flat.init(params, meas, ref, state) == 0
    (s0,) = flat.gen("init", meas, ref, params)
    assert np.array_equal(state, s0)
    msg = getattr(flat.lib, flat.p + "status_message")
    msg.restype = ctypes.c_char_p
    assert b"finite" in msg(3) and msg(0).startswith(b"success")


# ---------------------------------------------------------------------------------------------
# CasADi ABI


def test_casadi_external_loads_every_function(fns):
    casadi = pytest.importorskip("casadi")
    lib = compile_shared(_sources("mrm_aci"), "mrm_aci_casadi", flags=[*WARN, "-O2"])
    gen = GeneratedC(lib, list(fns.values()))
    spec = load_spec(None)
    rng = np.random.default_rng(11)
    for name, fn in fns.items():
        f = casadi.external(f"mrm_{name}", str(lib))
        assert f.n_in() == len(fn.inputs) and f.n_out() == len(fn.outputs)
        assert [f.name_in(i) for i in range(f.n_in())] == [p.name for p in fn.inputs]
        assert [f.name_out(i) for i in range(f.n_out())] == [p.name for p in fn.outputs]
        for i, p in enumerate(fn.inputs):
            sp_ = f.sparsity_in(i)
            assert sp_.size1() == p.size and sp_.size2() == 1 and sp_.is_dense()
        x = physical_inputs(fn, spec, rng.random((1, n_draws(fn))))
        x = [a[0] for a in x]
        got = f(*x)
        got = [got] if len(fn.outputs) == 1 else got
        ref = gen(name, *x)
        for g, r in zip(got, ref, strict=True):
            assert np.array_equal(np.asarray(g).reshape(-1), r)


def test_casadi_abi_null_arguments(fns):
    """CasADi conventions: NULL arg[i] reads zeros, NULL res[i] is skipped (goes to w)."""
    lib = ctypes.CDLL(str(compile_shared(_sources("mrm_aci"), "mrm_aci_abi", flags=[*WARN, "-O2"])))
    fn = fns["u3"]
    D = ctypes.POINTER(ctypes.c_double)
    sz = [ctypes.c_longlong() for _ in range(4)]
    assert lib.mrm_u3_work(*[ctypes.byref(s) for s in sz]) == 0
    assert [s.value for s in sz] == [3, 1, 0, 1]
    jp = np.ascontiguousarray(physical_inputs(fn, load_spec(None), np.full((1, n_draws(fn)), 0.7))[2][0])
    out = np.zeros(1)
    w = np.zeros(sz[3].value)
    arg = (D * 3)(None, None, jp.ctypes.data_as(D))
    res = (D * 1)(out.ctypes.data_as(D))
    assert lib.mrm_u3(arg, res, None, w.ctypes.data_as(D), 0) == 0
    assert out[0] == 0.0  # l = 0 and w_c = 0 give grad J = 0
    res_null = (D * 1)(None)
    assert lib.mrm_u3(arg, res_null, None, w.ctypes.data_as(D), 0) == 0
    sp_in = ctypes.CFUNCTYPE(ctypes.POINTER(ctypes.c_longlong), ctypes.c_longlong)(("mrm_u3_sparsity_in", lib))
    p = sp_in(1)
    n = fn.inputs[1].size
    assert [p[k] for k in range(4 + n)] == [n, 1, 0, n, *range(n)]
    assert not sp_in(3)


def _external_outputs(f, x: list[np.ndarray]) -> list[np.ndarray]:
    """casadi.external on a batch: inputs (batch, size) -> outputs (batch, size), one map call."""
    out = f.map(x[0].shape[0])(*[a.T for a in x])
    out = [out] if f.n_out() == 1 else out
    return [np.asarray(o).T.reshape(x[0].shape[0], -1) for o in out]


def test_casadi_external_f32_is_the_float_library(fns):
    """casadi.external passes double to the float library's entries: they must return the float law's
    values, bit for bit the flat API (init, step) and the _eval code (every function) on the inputs
    rounded to float (both round to nearest and run the same float code; widening is exact)."""
    casadi = pytest.importorskip("casadi")
    base, prefix, extra = LIBS["single"]
    lib = compile_shared(_sources(base), f"{base}_casadi", flags=[*WARN, *extra, "-O2"])
    flat = Flat(lib, "single", fns)
    spec = load_spec(None)
    rng = np.random.default_rng(17)
    for name, fn in fns.items():
        f = casadi.external(f"{prefix}{name}", str(lib))
        assert [f.name_in(i) for i in range(f.n_in())] == [p.name for p in fn.inputs]
        assert [f.name_out(i) for i in range(f.n_out())] == [p.name for p in fn.outputs]
        x = physical_inputs(fn, spec, rng.random((8, n_draws(fn))))
        got = _external_outputs(f, x)
        ref = flat.gen(name, *x)  # float32 _eval on the inputs rounded to float
        for g, r in zip(got, ref, strict=True):
            assert r.dtype == np.float32 and np.array_equal(g, r.astype(np.float64)), name
    state, meas, ref = _physical(flat, fns)
    params = flat.default_params()
    out = np.zeros(flat.n_out, np.float32)
    s = state.copy()
    assert flat.step(params, s, meas, ref, out) == 0
    u, nxt, diag = (np.asarray(v).reshape(-1) for v in casadi.external(f"{prefix}step", str(lib))(
        state.astype(np.float64), meas.astype(np.float64), ref.astype(np.float64), params.astype(np.float64)))
    assert np.array_equal(np.concatenate([u, diag]), out.astype(np.float64)) and np.array_equal(nxt, s)
    s0 = np.zeros_like(state)
    assert flat.init(params, meas, ref, s0) == 0
    st0 = casadi.external(f"{prefix}init", str(lib))(meas.astype(np.float64), ref.astype(np.float64),
                                                       params.astype(np.float64))
    assert np.array_equal(np.asarray(st0).reshape(-1), s0.astype(np.float64))


def test_casadi_external_f32_within_the_single_budget(fns):
    """Through casadi.external, float library minus double library stays within the manifest's budgets
    of each output signal (single plus double: the double library stands in for the exact value), on
    the budget's own samples (pipeline.budgets.error_budgets' seed and order), where a sampled budget is the
    largest bound at exactly these points."""
    casadi = pytest.importorskip("casadi")
    import json

    from mrm_codegen.pipeline.budgets import BUDGET_SAMPLES, BUDGET_SEED

    libs = {prec: compile_shared(_sources(LIBS[prec][0]), f"{LIBS[prec][0]}_casadi",
                                 flags=[*WARN, *LIBS[prec][2], "-O2"]) for prec in LIBS}
    manifest = json.loads((ROOT / "generated" / "manifest.json").read_text())
    assert set(manifest["c"]["casadi_abi"]["casadi_real"].values()) == {"double"}
    assert manifest["c"]["casadi_abi"]["computes_in"] == {"double": "double", "single": "float"}
    spec = load_spec(None)
    rng = np.random.default_rng(BUDGET_SEED)
    for entry in manifest["functions"]:
        fn = fns[entry["name"]]
        draws = rng.random((BUDGET_SAMPLES, n_draws(fn)))
        x = sample_inputs(fn, spec, draws, param_values(spec))
        f32, f64 = (_external_outputs(casadi.external(entry["c_symbol"][prec], str(libs[prec])), x)
                    for prec in ("single", "double"))
        for k, port in enumerate(entry["outputs"]):
            b = [sig["error_budget"] for sig in port["signals"]]
            budget = np.array([e.get("single_bound", e.get("single_sampled")) for e in b]) + np.array(
                [e.get("double_bound", e.get("double_sampled")) for e in b])
            err = np.max(np.abs(f32[k] - f64[k]), axis=0)
            assert np.all(err <= budget), (fn.name, port["name"], err, budget)
            assert np.any(err > 0), (fn.name, port["name"])  # float really ran (double would give 0)


@pytest.mark.parametrize("name", ["u3", "step"])
def test_casadi_abi_f32_null_arguments_and_work_sizes(fns, name):
    """The float library's entries take double arrays; NULL arg[i] reads zeros, NULL res[i] is not
    written, and the entry needs no work area (sz_w = 0; it is called with w = NULL): its float copies
    live in a local array, since reading floats through the caller's double w would be undefined."""
    base, prefix, extra = LIBS["single"]
    lib = ctypes.CDLL(str(compile_shared(_sources(base), f"{base}_abi", flags=[*WARN, *extra, "-O2"])))
    D = ctypes.POINTER(ctypes.c_double)
    fn = fns[name]
    sz = [ctypes.c_longlong() for _ in range(4)]
    assert getattr(lib, f"{prefix}{name}_work")(*[ctypes.byref(v) for v in sz]) == 0
    assert [v.value for v in sz] == [len(fn.inputs), len(fn.outputs), 0, 0]
    szb = [ctypes.c_longlong() for _ in range(4)]
    assert getattr(lib, f"{prefix}{name}_work_bytes")(*[ctypes.byref(v) for v in szb]) == 0
    ptr = ctypes.sizeof(ctypes.c_void_p)
    assert [v.value for v in szb] == [len(fn.inputs) * ptr, len(fn.outputs) * ptr, 0, 0]
    x = [np.ascontiguousarray(a[0]) for a in
         physical_inputs(fn, load_spec(None), np.random.default_rng(3).random((1, n_draws(fn))))]
    x0 = [np.zeros_like(x[0]), *x[1:]]  # input 0 is never a parameter vector (NULL params divide by 0)
    entry = getattr(lib, f"{prefix}{name}")

    def call(args, want):
        outs = [np.full(p.size, 7.0) for p in fn.outputs]
        arg = (D * len(args))(*[None if a is None else a.ctypes.data_as(D) for a in args])
        res = (D * len(outs))(*[o.ctypes.data_as(D) if k in want else None for k, o in enumerate(outs)])
        assert entry(arg, res, None, None, 0) == 0
        return outs

    every = range(len(fn.outputs))
    explicit = call(x0, every)
    with_null = call([None, *x[1:]], every)
    assert all(np.array_equal(a, b) for a, b in zip(explicit, with_null, strict=True))
    assert not any(np.all(o == 7.0) for o in explicit)
    skipped = call(x0, [0])  # NULL results after the first: not written
    assert np.array_equal(skipped[0], explicit[0])
    assert all(np.all(o == 7.0) for o in skipped[1:])


# ---------------------------------------------------------------------------------------------
# build files, example program, emit_c_core


def test_makefile_builds_static_library_and_main_runs(tmp_path):
    work = tmp_path / "c"
    shutil.copytree(CDIR, work)
    res = subprocess.run(["make", "-s", "CFLAGS=-std=c99 -O2 -Wall -Wextra -Wpedantic -Werror"], cwd=work,
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
    assert (work / "libmrm_aci.a").exists()
    run = subprocess.run([str(work / "main")], capture_output=True, text=True, timeout=30)
    assert run.returncode == 0, run.stdout
    lines = run.stdout.strip().splitlines()
    assert len(lines) == 8 and all("u1 =" in ln and "u2 =" in ln for ln in lines)


@pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake not installed")
def test_cmake_builds(tmp_path):
    build = tmp_path / "build"
    cfg = subprocess.run(["cmake", "-S", str(CDIR), "-B", str(build), "-DCMAKE_C_FLAGS=-Werror"],
                         capture_output=True, text=True)
    assert cfg.returncode == 0, cfg.stderr
    res = subprocess.run(["cmake", "--build", str(build)], capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
    run = subprocess.run([str(build / "mrm_aci_example")], capture_output=True, text=True, timeout=30)
    assert run.returncode == 0


@pytest.mark.parametrize("prec", ["double", "single"])
def test_emit_c_core_is_self_contained(fns, prec, tmp_path):
    """The plant engineer's entry: one function, only math.h, one pointer per port; equals the library."""
    fn = fns["torque_estimate"]
    src = emit_c_core(fn, "plant_torque_estimate", prec)
    assert re.findall(r"#include\s*<([^>]+)>", src) == ["math.h"]
    ct = "double" if prec == "double" else "float"
    assert f"void plant_torque_estimate(const {ct}* meas, const {ct}* jparams, {ct}* torque)" in src
    flags = [*WARN, "-O2"] + (["-Wdouble-promotion"] if prec == "single" else [])
    lib = compile_shared({"core.c": src}, "core", flags=flags, cache_dir=tmp_path)
    assert compile_shared({"core.c": src}, "core", flags=flags, cache_dir=tmp_path) == lib  # cached
    base, prefix, extra = LIBS[prec]
    full = compile_shared(_sources(base), base, flags=[*WARN, *extra, "-O2"], cache_dir=tmp_path)
    x = [a[0] for a in physical_inputs(fn, load_spec(None), np.full((1, n_draws(fn)), 0.3))]
    (tau,) = GeneratedC(lib, [fn], prec, prefix="plant_", suffix="")("torque_estimate", *x)
    (tau_lib,) = GeneratedC(full, [fn], prec, prefix=prefix)("torque_estimate", *x)
    assert np.isfinite(tau).all() and np.array_equal(tau, tau_lib)


def test_compile_shared_reports_errors(tmp_path):
    with pytest.raises(RuntimeError, match="compilation failed"):
        compile_shared({"bad.c": "int f(void) { return }\n"}, "bad", cache_dir=tmp_path)
