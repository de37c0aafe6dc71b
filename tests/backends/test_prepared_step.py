"""The prepared step (issue 15 item 3): ``prepare(params) → prepared`` and ``step_prepared``.

- the hoisting is derived: every value the split moves into ``prepare`` depends on ``params`` only, every
  value left in ``step_prepared`` on something else, and the 2 ``atan`` and every IR reciprocal of a
  parameter expression end up in ``prepare``;
- the composition is the plain step bit for bit: the compiled C (double and float32, libm and the
  generated exp kernels, random draws of the input contract's physical ranges) and the NumPy module;
- safe by construction: for **every** element of params in turn, a one-ulp change without re-preparing is
  refused with ``ERR_STALE_PREPARED``, the state bitwise unchanged and out zeroed; after re-preparing the
  step runs and equals ``aci_step`` with the changed params.
"""

from __future__ import annotations

import ctypes
import re
import types

import numpy as np
import pytest
from tests_paths import SPECS

from mrm_codegen.backends.prepare import split
from mrm_codegen.backends.toolchain import compile_shared
from mrm_codegen.generate import build_files
from mrm_codegen.pipeline import build
from mrm_codegen.pipeline.inputs import sample_inputs
from mrm_codegen.spec.loader import load_spec
from mrm_codegen.symbolic.layout import Structure
from mrm_codegen.symbolic.parameters import param_values

pytestmark = [pytest.mark.compile]

OK, ERR_NULL, ERR_PARAMS = 0, 1, 2
N_DRAWS = 200


@pytest.fixture(scope="module")
def spec():
    return load_spec(None)


@pytest.fixture(scope="module")
def the_split(spec):
    return split(build.programs(Structure.from_spec(spec))["step"])


@pytest.fixture(scope="module", params=["libm", "kernels"])
def sources(request, spec, kernels_build) -> dict[str, str]:
    # kernels: the session's build (tests/conftest.py; the same C as a build from specs/reference.toml)
    files = kernels_build if request.param == "kernels" else build_files(spec, SPECS / "reference.toml", "both", True)
    return {name.removeprefix("c/"): data.decode() for name, data in files.items() if name.startswith("c/mrm_aci")}


def test_hoisted_values_depend_on_params_only_and_the_rest_does_not(the_split):
    prep, rest = the_split.prepare, the_split.step_prepared
    params = {ld.name for ld in prep.loads}
    assert params and {ld.port for ld in prep.loads} == {0}
    known = set(params)
    for s in prep.steps:
        assert {x.name for x in s.expr.free_symbols} <= known, s.name
        known.add(s.name)
    # nothing left behind: a step of step_prepared reads some state, meas or ref value (directly or not)
    k_params = rest.fn.input_index("params")
    param_like = {ld.name for ld in rest.loads if ld.port in (k_params, rest.fn.input_index("prepared"))}
    for s in rest.steps:
        free = {x.name for x in s.expr.free_symbols}
        assert not free <= param_like, f"{s.name} depends on params only but was not hoisted"
        param_like.discard(s.name)
    assert prep.transcendental_calls() == {"atan": 2}
    assert "atan" not in rest.transcendental_calls()
    recips = {s.name for s in build.programs(Structure.from_spec(load_spec(None)))["step"].steps
              if "reciprocal of a parameter expression" in s.note}
    assert len(recips) >= 30 and recips <= {s.name for s in prep.steps}
    # the prepared port: one named field per hoisted value the step reads, each with its equation
    fields = the_split.fields
    assert len({f.name for f in fields}) == len(fields) > 0
    assert all(f.meaning.startswith(("(", "docs/")) for f in fields), [f.meaning for f in fields][:3]
    assert set(the_split.depends_on()["j1_tan_limit"]) == {"j1_c_F", "j1_tau_clamp"}
    # each field's formula names only parameters and fields (never an internal value such as cse1 = 2 pi T)
    shown = {f.name for f in fields} | params
    for f in fields:
        words = set(re.findall(r"[A-Za-z_]\w*", f.meaning.split(f"{f.name} = ", 1)[1]))
        assert words - {"pi", "Min", "Max", "atan"} <= shown, (f.name, f.meaning)


def test_numpy_prepared_pair_composes_to_the_step_bit_for_bit(spec):
    st = Structure.from_spec(spec)
    params = param_values(spec)
    mod = types.ModuleType("mrm_np")
    exec(build.numpy_module(st, "mrm_", [], params), mod.__dict__)  # noqa: S102 - our own generated module
    init, step = build.controller_functions(st)
    draws = np.random.default_rng(15).random((N_DRAWS, sum(p.size for p in step.inputs)))
    state, meas, ref, par = sample_inputs(step, spec, draws, params)
    for dtype in (np.float64, np.float32):
        (prepared,) = mod.mrm_prepare(par, dtype=dtype)
        got = mod.mrm_step_prepared(state, meas, ref, par, prepared, dtype=dtype)
        want = mod.mrm_step(state, meas, ref, par, dtype=dtype)
        for g, w in zip(got, want, strict=True):
            assert g.dtype == w.dtype == dtype and g.tobytes() == w.tobytes()


class Flat:
    """The flat API of one precision through ctypes, with the prepared struct's size from the header."""

    def __init__(self, sources: dict[str, str], precision: str) -> None:
        base, self.p = ("mrm_aci", "mrm_") if precision == "double" else ("mrm_aci_f32", "mrm_f32_")
        src = {k: v for k, v in sources.items() if k.startswith(base + ".")}
        self.lib = ctypes.CDLL(str(compile_shared(src, base + "_prepared", flags=["-std=c99", "-O2"])))
        self.t = np.float64 if precision == "double" else np.float32
        self.size = {k: int(next(ln.split()[2] for ln in src[base + ".h"].splitlines()
                                 if ln.startswith(f"#define {self.p.upper()}N_{k} ")))
                     for k in ("U", "PARAMS", "STATE", "MEAS", "REF", "OUTPUT", "PREPARED")}
        ct, ut = (ctypes.c_double, ctypes.c_uint64) if precision == "double" else (ctypes.c_float, ctypes.c_uint32)
        self.status = {ln.split()[0].removeprefix(self.p.upper()): int(ln.split()[2].rstrip(","))
                       for ln in src[base + ".h"].splitlines()
                       if ln.startswith(f"    {self.p.upper()}") and " = " in ln}

        class Prepared(ctypes.Structure):
            _fields_ = [("values", ct * self.size["PREPARED"]), ("params_checksum", ut)]
        self.Prepared = Prepared

    @staticmethod
    def ptr(a):
        return None if a is None else a.ctypes.data_as(ctypes.c_void_p)

    def call(self, name: str, *args) -> int:
        return self.lib[self.p + name](*[a if isinstance(a, ctypes._Pointer) or a is None
                                         else self.ptr(a) for a in args])


def _draws(spec, flat: Flat, n: int, seed: int):
    st = Structure.from_spec(spec)
    _, step = build.controller_functions(st)
    params = param_values(spec)
    draws = np.random.default_rng(seed).random((n, sum(p.size for p in step.inputs)))
    return [np.ascontiguousarray(a, dtype=flat.t) for a in sample_inputs(step, spec, draws, params)]


@pytest.mark.parametrize("precision", ["double", "single"])
def test_c_prepared_step_equals_the_step_bit_for_bit(sources, spec, precision):
    flat = Flat(sources, precision)
    assert flat.status["ERR_STALE_PREPARED"] == 6
    state, meas, ref, params = _draws(spec, flat, N_DRAWS, 15)
    prep = flat.Prepared()
    n_ok = 0
    for k in range(N_DRAWS):
        assert flat.call("aci_prepare", params[k], ctypes.pointer(prep)) == OK
        s1, s2 = state[k].copy(), state[k].copy()
        o1, o2 = np.zeros(flat.size["OUTPUT"], flat.t), np.full(flat.size["OUTPUT"], 7, flat.t)
        st1 = flat.call("aci_step", params[k], s1, meas[k], ref[k], o1)
        st2 = flat.call("aci_step_prepared", params[k], ctypes.pointer(prep), s2, meas[k], ref[k], o2)
        assert st1 == st2 and o1.tobytes() == o2.tobytes() and s1.tobytes() == s2.tobytes(), k
        n_ok += st1 == OK
    assert n_ok > N_DRAWS * 0.9  # the draws exercise the law, not only its refusals


@pytest.mark.parametrize("precision", ["double", "single"])
def test_every_changed_parameter_is_refused_until_prepared_again(sources, spec, precision):
    flat = Flat(sources, precision)
    state, meas, ref, params = _draws(spec, flat, 1, 16)
    state, meas, ref, params = state[0], meas[0], ref[0], params[0]
    prep = flat.Prepared()
    assert flat.call("aci_prepare", params, ctypes.pointer(prep)) == OK
    stale = flat.status["ERR_STALE_PREPARED"]
    for k in range(flat.size["PARAMS"]):
        changed = params.copy()
        changed[k] = np.nextafter(changed[k], flat.t(np.inf))  # the smallest change: one ulp
        s, out = state.copy(), np.full(flat.size["OUTPUT"], 7, flat.t)
        assert flat.call("aci_step_prepared", changed, ctypes.pointer(prep), s, meas, ref, out) == stale, k
        assert s.tobytes() == state.tobytes() and not out.any()
        fresh = flat.Prepared()
        assert flat.call("aci_prepare", changed, ctypes.pointer(fresh)) == OK, k
        s2, o2 = state.copy(), np.zeros_like(out)
        assert flat.call("aci_step_prepared", changed, ctypes.pointer(fresh), s, meas, ref, out) == OK, k
        assert flat.call("aci_step", changed, s2, meas, ref, o2) == OK
        assert s.tobytes() == s2.tobytes() and out.tobytes() == o2.tobytes(), k
    # the old prepared still matches the unchanged params
    s, out = state.copy(), np.zeros(flat.size["OUTPUT"], flat.t)
    assert flat.call("aci_step_prepared", params, ctypes.pointer(prep), s, meas, ref, out) == OK


@pytest.mark.parametrize("precision", ["double", "single"])
def test_two_parameters_scaled_by_a_power_of_two_are_refused(sources, spec, precision):
    """Every pair of parameters scaled by the same power of two without re-preparing (the fuzz finding: a
    plain FNV-1a multiply never carries a change of the exponent bits downwards, so two such changes
    cancelled with probability about 2^-9 in float). The rotation of each round folds them into the low half."""
    flat = Flat(sources, precision)
    state, meas, ref, params = (a[0] for a in _draws(spec, flat, 1, 18))
    prep = flat.Prepared()
    assert flat.call("aci_prepare", params, ctypes.pointer(prep)) == OK
    stale = flat.status["ERR_STALE_PREPARED"]
    n = flat.size["PARAMS"]
    s, out = state.copy(), np.zeros(flat.size["OUTPUT"], flat.t)
    ran = []
    for scale in (flat.t(2.0**-4), flat.t(2.0)):
        for i in range(n):
            for j in range(i + 1, n):
                changed = params.copy()
                changed[[i, j]] *= scale
                if changed.tobytes() == params.tobytes():
                    continue  # both zero: nothing changed
                if flat.call("aci_step_prepared", changed, ctypes.pointer(prep), s, meas, ref, out) != stale:
                    ran.append((i, j, float(scale)))
    assert not ran, f"{len(ran)} stale pairs ran, e.g. {ran[:5]}"
    assert s.tobytes() == state.tobytes()


@pytest.mark.parametrize("precision", ["double", "single"])
def test_a_refused_prepare_leaves_a_prepared_that_the_step_refuses(sources, spec, precision):
    flat = Flat(sources, precision)
    state, meas, ref, params = (a[0] for a in _draws(spec, flat, 1, 17))
    bad = params.copy()
    bad[0] = np.nan
    prep = flat.Prepared()
    assert flat.call("aci_prepare", bad, ctypes.pointer(prep)) == ERR_PARAMS
    s, out = state.copy(), np.full(flat.size["OUTPUT"], 7, flat.t)
    assert flat.call("aci_step_prepared", bad, ctypes.pointer(prep), s, meas, ref, out) == \
        flat.status["ERR_STALE_PREPARED"]
    assert s.tobytes() == state.tobytes() and not out.any()
    assert flat.call("aci_prepare", params, None) == ERR_NULL
    assert flat.call("aci_step_prepared", params, None, s, meas, ref, out) == ERR_NULL and not out.any()
