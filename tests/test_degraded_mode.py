"""The degraded mode of the generated flat API (``mrm_aci_step_degraded``), on the compiled library.

A spec with a non-default ``[degraded]`` table (K = 3, R = 4, u_safe = (0.1, -0.2) Nm) is generated in
both precisions; a burst of NaN measurements longer than K + R must give the torque of the rule
(``backends/degraded.py`` :func:`degraded_torque`, the oracle), hold the state bitwise, return the step's
status, and the first valid sample must give exactly what ``mrm_aci_step`` gives from the held state with
its sample memory re-seeded by ``mrm_aci_init`` at that sample.
"""

from __future__ import annotations

import ctypes
import math

import numpy as np
import pytest
from tests_paths import SPECS

from mrm_codegen.backends.degraded import DegradedRule, degraded_torque
from mrm_codegen.backends.toolchain import compile_shared
from mrm_codegen.generate import build_files
from mrm_codegen.pipeline.inputs import degraded_rule
from mrm_codegen.spec.loader import load_spec, parse_spec

OK, ERR_NULL, ERR_INPUT = 0, 1, 3
RULE = DegradedRule(hold_periods=3, ramp_periods=4, safe_torque=(0.1, -0.2))
RESUME = degraded_rule(load_spec(None)).resume_state
TABLE = "\n[degraded]\nhold_periods = 3\nramp_periods = 4\nsafe_torque = [0.1, \"-200 mNm\"]\n"


@pytest.fixture(scope="module")
def sources() -> dict[str, str]:
    spec = parse_spec((SPECS / "reference.toml").read_text() + TABLE)
    files = build_files(spec, SPECS / "reference.toml", "both", False)
    return {name.removeprefix("c/"): data.decode() for name, data in files.items() if name.startswith("c/mrm_aci")}


class Flat:
    """The flat API of one precision, with the degraded struct as a ctypes Structure."""

    def __init__(self, sources: dict[str, str], precision: str, tmp) -> None:
        base, self.p = ("mrm_aci", "mrm_") if precision == "double" else ("mrm_aci_f32", "mrm_f32_")
        src = {k: v for k, v in sources.items() if k.startswith(base + ".")}
        self.lib = ctypes.CDLL(str(compile_shared(src, base + "_degraded", flags=["-std=c99", "-O2"],
                                                  cache_dir=tmp)))
        self.t = np.float64 if precision == "double" else np.float32
        ct = ctypes.c_double if precision == "double" else ctypes.c_float
        size = {k: int(next(ln.split()[2] for ln in src[base + ".h"].splitlines()
                            if ln.startswith(f"#define {self.p.upper()}N_{k} ")))
                for k in ("U", "PARAMS", "STATE", "MEAS", "REF", "OUTPUT")}
        self.size = size

        class Degraded(ctypes.Structure):
            _fields_ = [("u_safe", ct * size["U"]), ("hold_periods", ctypes.c_long),
                        ("ramp_periods", ctypes.c_long), ("u_last", ct * size["U"]), ("n_bad", ctypes.c_long)]
        self.dg = Degraded()
        self.lib[self.p + "degraded_init"](ctypes.byref(self.dg))

    def arr(self, what: str) -> np.ndarray:
        return np.zeros(self.size[what], self.t)

    @staticmethod
    def ptr(a):
        return None if a is None else a.ctypes.data_as(ctypes.c_void_p)

    def call(self, name: str, *args) -> int:
        return self.lib[self.p + name](*args)


def _meas(flat: Flat, k: int) -> tuple[np.ndarray, np.ndarray]:
    """A slowly moving in-range sample (q_link, theta_motor = gear q_link, tau_motor 0; q_d ahead)."""
    meas, ref = flat.arr("MEAS"), flat.arr("REF")
    q = 0.01 * math.sin(0.01 * k)
    meas[0::3], meas[1::3] = q, 100.0 * q
    ref[0::3] = q + 0.002
    return meas, ref


@pytest.mark.parametrize("precision", ["double", "single"])
def test_nan_burst_follows_the_rule_holds_the_state_and_resumes_exactly(sources, precision, tmp_path):
    flat = Flat(sources, precision, tmp_path)
    assert (flat.dg.hold_periods, flat.dg.ramp_periods) == (3, 4)
    assert list(flat.dg.u_last) == pytest.approx([0.1, -0.2], rel=1e-7)  # u_safe before the first OK step
    params, state, out = flat.arr("PARAMS"), flat.arr("STATE"), flat.arr("OUTPUT")
    flat.call("default_params", flat.ptr(params))
    meas, ref = _meas(flat, 0)
    assert flat.call("aci_init", *map(flat.ptr, (params, meas, ref, state))) == OK
    for k in range(1, 40):
        meas, ref = _meas(flat, k)
        assert flat.call("aci_step_degraded", *map(flat.ptr, (params, state, meas, ref)), ctypes.byref(flat.dg),
                         flat.ptr(out)) == OK
    u_last = out[:flat.size["U"]].astype(float).copy()
    assert np.any(u_last != 0) and list(flat.dg.u_last) == list(u_last)
    held = state.copy()
    bad = meas.copy()
    bad[2] = np.nan  # joint 1's torque reading: a bus error
    eps = 1e-15 if precision == "double" else 2e-7  # rounding of one product and sum, |u| <= 1 Nm (abs floor)
    for m in range(1, RULE.hold_periods + RULE.ramp_periods + 3):
        status = flat.call("aci_step_degraded", *map(flat.ptr, (params, state, bad, ref)), ctypes.byref(flat.dg),
                           flat.ptr(out))
        assert status == ERR_INPUT
        assert out[:flat.size["U"]] == pytest.approx(degraded_torque(m, u_last, RULE), rel=eps, abs=eps), m
        assert np.all(out[flat.size["U"]:] == 0)
        assert state.tobytes() == held.tobytes()
    assert flat.dg.n_bad == RULE.hold_periods + RULE.ramp_periods  # saturated
    # the first valid sample: exactly the plain step from the held state with its sample memory re-seeded by
    # init at this sample (the resume; RESUME: where pos_prev, vel_filt, l_prev, ldot_filt sit)
    twin_state, twin_out, fresh = state.copy(), out.copy(), state.copy()
    assert flat.call("aci_init", *map(flat.ptr, (params, meas, ref, fresh))) == OK
    twin_state[list(RESUME)] = fresh[list(RESUME)]
    assert np.any(twin_state != state)  # the memory was stale: the re-seeding is seen
    assert flat.call("aci_step", *map(flat.ptr, (params, twin_state, meas, ref, twin_out))) == OK
    assert flat.call("aci_step_degraded", *map(flat.ptr, (params, state, meas, ref)), ctypes.byref(flat.dg),
                     flat.ptr(out)) == OK
    assert out.tobytes() == twin_out.tobytes() and state.tobytes() == twin_state.tobytes()
    assert flat.dg.n_bad == 0


@pytest.mark.parametrize("precision", ["double", "single"])
def test_corrupted_or_missing_degraded_struct_gives_zero_torque(sources, precision, tmp_path):
    flat = Flat(sources, precision, tmp_path)
    params, state, out = flat.arr("PARAMS"), flat.arr("STATE"), flat.arr("OUTPUT")
    flat.call("default_params", flat.ptr(params))
    meas, ref = _meas(flat, 0)
    assert flat.call("aci_init", *map(flat.ptr, (params, meas, ref, state))) == OK
    bad = meas.copy()
    bad[0] = np.inf
    flat.dg.u_last[0] = math.nan
    out[:] = 7
    assert flat.call("aci_step_degraded", *map(flat.ptr, (params, state, bad, ref)), ctypes.byref(flat.dg),
                     flat.ptr(out)) == ERR_INPUT
    assert np.all(out == 0)
    out[:] = 7
    assert flat.call("aci_step_degraded", *map(flat.ptr, (params, state, meas, ref)), None, flat.ptr(out)) == ERR_NULL
    assert np.all(out == 0)


def test_header_states_the_rule_with_the_specs_numbers(sources):
    for name in ("mrm_aci.h", "mrm_aci_f32.h"):
        h = sources[name]
        assert "K = 3 periods, R = 4 periods, u_safe = {0.1, -0.2} Nm" in h, name
        assert "(u_safe - u_last) (m - K) / R" in h


def test_the_python_rule():
    u = [0.5, -0.5]
    assert degraded_torque(3, u, RULE) == u
    assert degraded_torque(5, u, RULE) == pytest.approx([0.5 + (0.1 - 0.5) * 0.5, -0.5 + (-0.2 + 0.5) * 0.5])
    assert degraded_torque(7, u, RULE) == [0.1, -0.2]
    with pytest.raises(ValueError, match="ramp_periods"):
        DegradedRule(0, 0, (0.0,))


def test_resume_reseeds_exactly_the_sample_memory_fields():
    from mrm_codegen.pipeline.build import build_functions

    step = build_functions(load_spec(None))[0]
    names = [step.port("state").signals[k].name for k in RESUME]
    assert names == [f"j{j}_{f}" for j in (1, 2) for f in ("pos_prev", "vel_filt", "l_prev", "ldot_filt")]
