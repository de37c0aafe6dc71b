"""The flat API binds the eval functions' ports by name (backends/c/library.py ``eval_args``): a step whose
ports are declared in another order gives a library whose ``aci_step`` calls its eval function in that order:
the flat step equals that library's own eval function called in its declared order, bit for bit, and the
declared library's step to rounding (the lowering schedules the reordered function's operations in another
order, so the bits may differ; a positional binding would swap state, meas, ref and params, an O(1) change)."""

from __future__ import annotations

import ctypes
import dataclasses
import re

import numpy as np
import pytest

from mrm_codegen.backends import c
from mrm_codegen.backends.toolchain import compile_shared
from mrm_codegen.options import Options, Precision
from mrm_codegen.pipeline import interface
from mrm_codegen.pipeline.inputs import n_draws, physical_inputs

WARN = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-O2"]
#: the step's ports reordered: inputs (state, meas, ref, params) → (params, ref, state, meas), outputs
#: (u, state_next, diag) → (diag, u, state_next)
IN_ORDER, OUT_ORDER = ("params", "ref", "state", "meas"), ("diag", "u", "state_next")


@pytest.fixture(scope="module")
def libraries(reference_spec):
    iface = interface.describe(reference_spec, Options.parse("double", "libm", "host", both=True))
    step = iface.step
    permuted = dataclasses.replace(step, inputs=tuple(step.port(n) for n in IN_ORDER),
                                   outputs=tuple(step.port(n) for n in OUT_ORDER))
    texts = {}
    for label, fn in (("declared", step), ("permuted", permuted)):
        texts[label] = c.emit_controller_library(fn, iface.init, iface.components, iface.params.vector,
                                                 Precision.DOUBLE, degraded=iface.degraded)
    return iface, texts


def test_the_flat_api_calls_the_eval_function_in_the_declared_order(libraries):
    _, texts = libraries
    src = texts["permuted"]["mrm_aci.c"]
    call = re.search(r"mrm_step_eval\(([^;]*)\);", src.split("int mrm_aci_step(")[1]).group(1)
    assert [a.strip() for a in call.split(",")] == ["params->v", "ref->v", "state->v", "meas->v",
                                                    "out->v + MRM_N_U", "out->v", "next.v"]
    proto = re.search(r"void mrm_step_eval\(([^)]*)\)", src).group(1)
    assert [a.split("*")[-1].strip() for a in proto.split(",")] == [*IN_ORDER, *OUT_ORDER]


#: relative and absolute tolerance between the two libraries' steps: the reordered schedule rounds its
#: intermediates differently (one step from the same inputs: a few ulps each, 1e-9 is about 1e7 ulps of double),
#: while a swapped binding changes the outputs by O(1)
RTOL = ATOL = 1e-9


def _ptr(a: np.ndarray):
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


def test_a_permuted_step_is_bound_by_name(libraries):
    iface, texts = libraries
    step = iface.step
    rng = np.random.default_rng(11)
    x = physical_inputs(step, iface.spec, rng.random((8, n_draws(step))))
    n_u, n_diag, n_state = (step.port(n).size for n in ("u", "diag", "state_next"))
    libs = {label: ctypes.CDLL(str(compile_shared(files, f"mrm_aci_{label}", flags=WARN)))
            for label, files in texts.items()}
    params = np.zeros(step.port("params").size)
    libs["declared"].mrm_default_params(_ptr(params))
    flat = {}
    for label, lib in libs.items():
        rows = []
        for k in range(x[0].shape[0]):
            state, meas, ref = (np.array(a[k], dtype=np.float64) for a in x[:3])  # copies: the step writes state
            given = {"state": state.copy(), "meas": meas, "ref": ref, "params": params}
            out = np.zeros(n_u + n_diag)
            assert lib.mrm_aci_step(_ptr(params), _ptr(state), _ptr(meas), _ptr(ref), _ptr(out)) == 0
            rows.append(np.concatenate([out, state]))
            if label == "permuted":  # its own eval function, called in the order it declares
                res = {"u": np.zeros(n_u), "diag": np.zeros(n_diag), "state_next": np.zeros(n_state)}
                lib.mrm_step_eval(*(_ptr(given[n]) for n in IN_ORDER), *(_ptr(res[n]) for n in OUT_ORDER))
                assert np.concatenate([res["u"], res["diag"], res["state_next"]]).tobytes() == rows[-1].tobytes()
        flat[label] = np.array(rows)
    np.testing.assert_allclose(flat["permuted"], flat["declared"], rtol=RTOL, atol=ATOL)
