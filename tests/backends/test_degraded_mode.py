"""The degraded mode of the generated flat API (``mrm_aci_step_degraded``), on the compiled library.

A spec with a non-default ``[degraded]`` table (K = 3, Rh = 2, H = 5, R = 4, F = 3, u_safe = (0.1, -0.2) Nm)
is generated in both precisions; along OK steps the holding torque u_hold must be the low-pass of
tau_F_hat / gear of ``backends/degraded.py`` :func:`holding_update` (the oracle, run in the library's own
precision, so bitwise); a burst of NaN measurements longer than K + Rh + H + R must give the torque of the
rule (:func:`degraded_torque`) in every phase, hold the state and u_hold bitwise, return the step's status,
and the first valid sample must give exactly what ``mrm_aci_step`` gives from the held state with its sample
memory re-seeded by ``mrm_aci_init`` at that sample. With the filter off (F = 0, Rh = R, H = 0) the library
must give the rule without a holding torque (hold, ramp to u_safe, u_safe), written out independently here.
"""

from __future__ import annotations

import ctypes
import math

import numpy as np
import pytest
from tests_paths import SPECS

from mrm_codegen.backends.degraded import DegradedRule, between, degraded_torque, holding_sample, holding_update
from mrm_codegen.backends.toolchain import compile_shared
from mrm_codegen.generate import build_files
from mrm_codegen.pipeline.inputs import degraded_rule
from mrm_codegen.spec.loader import load_spec, parse_spec

pytestmark = [pytest.mark.compile]

OK, ERR_NULL, ERR_INPUT = 0, 1, 3
SOURCE = degraded_rule(load_spec(None)).holding_source
RULES = {
    "holding": DegradedRule(hold_periods=3, ramp_periods=4, safe_torque=(0.1, -0.2), holding_ramp_periods=2,
                            holding_periods=5, holding_filter_periods=3, holding_source=SOURCE),
    "off": DegradedRule(hold_periods=3, ramp_periods=4, safe_torque=(0.1, -0.2), holding_ramp_periods=4,
                        holding_periods=0, holding_filter_periods=0, holding_source=SOURCE),
}
RESUME = degraded_rule(load_spec(None)).resume_state
TABLES = {
    "holding": "\n[degraded]\nhold_periods = 3\nholding_ramp_periods = 2\nholding_periods = 5\nramp_periods = 4\n"
               "holding_filter_periods = 3\nsafe_torque = [0.1, \"-200 mNm\"]\n",
    "off": "\n[degraded]\nhold_periods = 3\nholding_ramp_periods = 4\nholding_periods = 0\nramp_periods = 4\n"
           "holding_filter_periods = 0\nsafe_torque = [0.1, \"-200 mNm\"]\n",
}
PRECISIONS = ["double", "single"]


@pytest.fixture(scope="module", params=list(TABLES))
def generated(request) -> tuple[str, dict[str, str]]:
    spec = parse_spec((SPECS / "reference.toml").read_text() + TABLES[request.param])
    rule = degraded_rule(spec)
    assert (rule.hold_periods, rule.holding_ramp_periods, rule.holding_periods, rule.ramp_periods,
            rule.holding_filter_periods, rule.safe_torque, rule.holding_source) == \
        tuple(getattr(RULES[request.param], k) for k in ("hold_periods", "holding_ramp_periods", "holding_periods",
                                                         "ramp_periods", "holding_filter_periods", "safe_torque",
                                                         "holding_source"))
    files = build_files(spec, SPECS / "reference.toml", "both", False)
    return request.param, {name.removeprefix("c/"): data.decode() for name, data in files.items()
                           if name.startswith("c/mrm_aci")}


class Flat:
    """The flat API of one precision, with the degraded struct as a ctypes Structure."""

    def __init__(self, sources: dict[str, str], precision: str) -> None:
        base, self.p = ("mrm_aci", "mrm_") if precision == "double" else ("mrm_aci_f32", "mrm_f32_")
        src = {k: v for k, v in sources.items() if k.startswith(base + ".")}
        self.lib = ctypes.CDLL(str(compile_shared(src, base + "_degraded", flags=["-std=c99", "-O2"])))
        self.t = np.float64 if precision == "double" else np.float32
        ct = ctypes.c_double if precision == "double" else ctypes.c_float
        size = {k: int(next(ln.split()[2] for ln in src[base + ".h"].splitlines()
                            if ln.startswith(f"#define {self.p.upper()}N_{k} ")))
                for k in ("U", "PARAMS", "STATE", "MEAS", "REF", "OUTPUT")}
        self.size = size

        class Degraded(ctypes.Structure):
            _fields_ = [("u_safe", ct * size["U"]), ("hold_periods", ctypes.c_long),
                        ("ramp_periods", ctypes.c_long), ("u_last", ct * size["U"]), ("n_bad", ctypes.c_long),
                        ("holding_ramp_periods", ctypes.c_long), ("holding_periods", ctypes.c_long),
                        ("holding_filter_periods", ctypes.c_long), ("u_hold", ct * size["U"])]
        self.dg = Degraded()
        self.lib[self.p + "degraded_init"](ctypes.byref(self.dg))

    def arr(self, what: str) -> np.ndarray:
        return np.zeros(self.size[what], self.t)

    def vec(self, field: str) -> np.ndarray:
        """A field of the degraded struct as an array of the library's type."""
        return np.array(list(getattr(self.dg, field)), dtype=self.t)

    @staticmethod
    def ptr(a):
        return None if a is None else a.ctypes.data_as(ctypes.c_void_p)

    def call(self, name: str, *args) -> int:
        return self.lib[self.p + name](*args)

    def step(self, params, state, meas, ref, out) -> int:
        return self.call("aci_step_degraded", *map(self.ptr, (params, state, meas, ref)), ctypes.byref(self.dg),
                         self.ptr(out))


def _meas(flat: Flat, k: int) -> tuple[np.ndarray, np.ndarray]:
    """A slowly moving in-range sample (q_link; theta_motor = gear q_link plus a torsion of a few motor
    counts, so that tau_F_hat, and with it the holding torque, is not 0; tau_motor 0; q_d ahead)."""
    meas, ref = flat.arr("MEAS"), flat.arr("REF")
    q = 0.01 * math.sin(0.01 * k)
    meas[0::3], meas[1::3] = q, 100.0 * q + np.array([0.02, -0.03]) * (1.0 + 0.2 * math.sin(0.3 * k))
    ref[0::3] = q + 0.002
    return meas, ref


def _u_hold(flat: Flat, u_hold: list, out: np.ndarray, params: np.ndarray, rule: DegradedRule) -> list:
    """The oracle's u_hold after an OK step, in the library's precision."""
    return holding_update([flat.t(v) for v in u_hold], [flat.t(v) for v in out], [flat.t(v) for v in params], rule)


@pytest.mark.parametrize("precision", PRECISIONS)
def test_nan_burst_follows_the_rule_holds_the_state_and_resumes_exactly(generated, precision):
    name, sources = generated
    rule = RULES[name]
    flat = Flat(sources, precision)
    n = flat.size["U"]
    assert (flat.dg.hold_periods, flat.dg.holding_ramp_periods, flat.dg.holding_periods, flat.dg.ramp_periods,
            flat.dg.holding_filter_periods) == (rule.hold_periods, rule.holding_ramp_periods, rule.holding_periods,
                                                rule.ramp_periods, rule.holding_filter_periods)
    assert list(flat.dg.u_last) == pytest.approx([0.1, -0.2], rel=1e-7)  # u_safe before the first OK step
    assert flat.vec("u_hold").tobytes() == flat.vec("u_safe").tobytes()
    params, state, out = flat.arr("PARAMS"), flat.arr("STATE"), flat.arr("OUTPUT")
    flat.call("default_params", flat.ptr(params))
    meas, ref = _meas(flat, 0)
    assert flat.call("aci_init", *map(flat.ptr, (params, meas, ref, state))) == OK
    u_hold = list(flat.vec("u_hold"))
    for k in range(1, 40):
        meas, ref = _meas(flat, k)
        assert flat.step(params, state, meas, ref, out) == OK
        u_hold = _u_hold(flat, u_hold, out, params, rule)
        assert flat.vec("u_hold").tobytes() == np.array(u_hold, flat.t).tobytes(), k  # the filter, bitwise
    u_last = out[:n].copy()
    assert np.any(u_last != 0) and flat.vec("u_last").tobytes() == u_last.tobytes()
    samples = holding_sample([flat.t(v) for v in out], [flat.t(v) for v in params], rule)
    if rule.holding_filter_periods:
        # tau_F_hat of the torsion: a holding torque of a few mNm, of the torsion's sign per joint, not u_safe
        assert all(abs(s) > 1e-3 for s in samples) and samples[0] > 0 > samples[1], samples
        assert np.all(np.sign(flat.vec("u_hold")) == np.sign(samples))
        assert np.all(flat.vec("u_hold") != flat.vec("u_safe"))
    else:
        assert flat.vec("u_hold").tobytes() == flat.vec("u_safe").tobytes()  # F = 0: never updated
    held, held_hold = state.copy(), flat.vec("u_hold")
    bad = meas.copy()
    bad[2] = np.nan  # joint 1's torque reading: a bus error
    eps = 1e-15 if precision == "double" else 2e-7  # rounding of one product and sum, |u| <= 1 Nm (abs floor)
    K, Rh, H = rule.hold_periods, rule.holding_ramp_periods, rule.holding_periods
    phases = set()
    for m in range(1, rule.end + 3):
        assert flat.step(params, state, bad, ref, out) == ERR_INPUT
        expect = degraded_torque(m, [flat.t(v) for v in u_last], rule, list(held_hold))
        if m <= K or K + Rh <= m <= K + Rh + H or m >= rule.end:  # hold, holding torque, safe state: exact
            phases.add("hold" if m <= K else "safe" if m >= rule.end else "holding")
            assert out[:n].tobytes() == np.array(expect, flat.t).tobytes(), m
        else:  # the ramps: within a few roundings, and between their end points
            phases.add("ramp")
            assert out[:n] == pytest.approx(expect, rel=eps, abs=eps), m
        assert np.all(out[n:] == 0)
        assert state.tobytes() == held.tobytes() and flat.vec("u_hold").tobytes() == held_hold.tobytes()
    assert phases == {"hold", "ramp", "holding", "safe"}
    assert flat.dg.n_bad == rule.end  # saturated
    if name == "off":  # the rule without a holding torque, as it was stated before it
        for m in range(1, rule.end + 3):
            frac = min(1.0, max(0.0, (m - K) / rule.ramp_periods))
            want = [float(u) + (s - float(u)) * frac for u, s in zip(u_last, rule.safe_torque, strict=True)]
            assert degraded_torque(m, [float(u) for u in u_last], rule) == pytest.approx(want, rel=1e-15, abs=1e-15)
    # the first valid sample: exactly the plain step from the held state with its sample memory re-seeded by
    # init at this sample (the resume; RESUME: where pos_prev, vel_filt, l_prev, ldot_filt sit)
    twin_state, twin_out, fresh = state.copy(), out.copy(), state.copy()
    assert flat.call("aci_init", *map(flat.ptr, (params, meas, ref, fresh))) == OK
    twin_state[list(RESUME)] = fresh[list(RESUME)]
    assert np.any(twin_state != state)  # the memory was stale: the re-seeding is seen
    assert flat.call("aci_step", *map(flat.ptr, (params, twin_state, meas, ref, twin_out))) == OK
    assert flat.step(params, state, meas, ref, out) == OK
    assert out.tobytes() == twin_out.tobytes() and state.tobytes() == twin_state.tobytes()
    assert flat.dg.n_bad == 0
    assert flat.vec("u_hold").tobytes() == np.array(_u_hold(flat, list(held_hold), out, params, rule),
                                                    flat.t).tobytes()


@pytest.mark.parametrize("precision", PRECISIONS)
def test_corrupted_or_missing_degraded_struct_gives_zero_torque(generated, precision):
    name, sources = generated
    flat = Flat(sources, precision)
    params, state, out = flat.arr("PARAMS"), flat.arr("STATE"), flat.arr("OUTPUT")
    flat.call("default_params", flat.ptr(params))
    meas, ref = _meas(flat, 0)
    assert flat.call("aci_init", *map(flat.ptr, (params, meas, ref, state))) == OK
    bad = meas.copy()
    bad[0] = np.inf
    corruptions = [("u_last", math.nan), ("u_hold", math.inf), ("u_safe", -math.nan), ("hold_periods", -1),
                   ("ramp_periods", 0), ("holding_ramp_periods", 0), ("holding_periods", -1),
                   ("holding_filter_periods", -2), ("holding_periods", 10**9)]
    for field, value in corruptions:
        flat.lib[flat.p + "degraded_init"](ctypes.byref(flat.dg))
        flat.dg.n_bad = 2
        if field.startswith("u_"):
            getattr(flat.dg, field)[0] = value
        else:
            setattr(flat.dg, field, value)
        out[:] = 7
        assert flat.step(params, state, bad, ref, out) == ERR_INPUT, field
        assert np.all(out == 0), field
        assert flat.dg.n_bad == 2, field  # a corrupted struct is left as it is
    out[:] = 7
    assert flat.call("aci_step_degraded", *map(flat.ptr, (params, state, meas, ref)), None, flat.ptr(out)) == ERR_NULL
    assert np.all(out == 0)


@pytest.mark.parametrize("precision", PRECISIONS)
def test_a_non_finite_holding_torque_restarts_from_the_sample(generated, precision):
    name, sources = generated
    rule = RULES[name]
    flat = Flat(sources, precision)
    params, state, out = flat.arr("PARAMS"), flat.arr("STATE"), flat.arr("OUTPUT")
    flat.call("default_params", flat.ptr(params))
    meas, ref = _meas(flat, 0)
    assert flat.call("aci_init", *map(flat.ptr, (params, meas, ref, state))) == OK
    flat.dg.u_hold[1] = math.nan
    meas, ref = _meas(flat, 1)
    assert flat.step(params, state, meas, ref, out) == OK
    sample = holding_sample([flat.t(v) for v in out], [flat.t(v) for v in params], rule)
    if rule.holding_filter_periods:
        assert flat.vec("u_hold")[1] == sample[1] and math.isfinite(sample[1])
        assert flat.vec("u_hold")[0] == _u_hold(flat, [flat.t(0.1), flat.t(-0.2)], out, params, rule)[0]
    else:
        assert math.isnan(flat.dg.u_hold[1])  # F = 0: u_hold is not used and not touched


def test_header_states_the_rule_with_the_specs_numbers(generated):
    name, sources = generated
    rule = RULES[name]
    for h in (sources["mrm_aci.h"], sources["mrm_aci_f32.h"]):
        assert (f"K = 3, Rh = {rule.holding_ramp_periods}, H = {rule.holding_periods}, R = 4, "
                f"F = {rule.holding_filter_periods} periods, u_safe = {{0.1, -0.2}} Nm") in h
        assert "u = u_last + (u_hold - u_last) (m - K) / Rh" in h
        assert "u = u_hold + (u_safe - u_hold) (m - K - Rh - H) / R" in h


def test_the_python_rule():
    rule = RULES["holding"]  # K = 3, Rh = 2, H = 5, R = 4: hold m <= 3, ramp m = 4, holding 5..10, ramp 11..13
    u, h = [0.5, -0.5], [0.3, 0.05]
    assert rule.end == 14
    assert degraded_torque(3, u, rule, h) == u
    assert degraded_torque(4, u, rule, h) == pytest.approx([0.4, -0.225])
    assert degraded_torque(5, u, rule, h) == h and degraded_torque(10, u, rule, h) == h
    assert degraded_torque(12, u, rule, h) == pytest.approx([0.3 + (0.1 - 0.3) * 0.5, 0.05 + (-0.2 - 0.05) * 0.5])
    assert degraded_torque(14, u, rule, h) == [0.1, -0.2] == degraded_torque(10**6, u, rule, h)
    off = RULES["off"]  # F = 0: the holding torque is u_safe
    assert degraded_torque(5, u, off, None) == pytest.approx([0.5 + (0.1 - 0.5) * 0.5, -0.5 + (-0.2 + 0.5) * 0.5])
    assert degraded_torque(7, u, off, None) == [0.1, -0.2] and off.end == 11
    # the ramps and the filter stay between their end points whatever the rounding
    assert between(1.0 + 2**-52, 1.0, -1.0) == 1.0 and between(-3.0, 1.0, -1.0) == -1.0 and between(0.5, -1, 1) == 0.5
    out = [0.0] * 40
    out[SOURCE[0][0]], out[SOURCE[1][0]] = 250.0, -7.0  # tau_F_hat [Nm]
    params = [0.0] * 153
    for (_, g, b), gear, umax in zip(SOURCE, (100.0, 50.0), (1.0, 0.5), strict=True):
        params[g], params[b] = gear, umax
    assert holding_sample(out, params, rule) == [1.0, -0.14]  # clamped to u_max; tau / gear
    assert holding_update([0.0, math.nan], out, params, rule) == pytest.approx([1.0 / 3.0, -0.14])
    assert holding_update([0.0, 0.0], out, params, off) == [0.0, 0.0]
    with pytest.raises(ValueError, match="ramp_periods"):
        DegradedRule(0, 0, (0.0,))
    with pytest.raises(ValueError, match="holding_ramp_periods"):
        DegradedRule(0, 1, (0.0,), holding_ramp_periods=0)
    with pytest.raises(ValueError, match="holding_filter_periods"):
        DegradedRule(0, 1, (0.0,), holding_filter_periods=-1)


def test_resume_reseeds_exactly_the_sample_memory_fields():
    from mrm_codegen.pipeline.build import build_functions

    step = build_functions(load_spec(None))[0]
    names = [step.port("state").signals[k].name for k in RESUME]
    assert names == [f"j{j}_{f}" for j in (1, 2) for f in ("pos_prev", "vel_filt", "l_prev", "ldot_filt")]


def test_holding_torque_reads_tau_F_hat_gear_and_u_max():
    from mrm_codegen.pipeline.build import build_functions

    step = build_functions(load_spec(None))[0]
    out = [s.name for s in (*step.port("u").signals, *step.port("diag").signals)]
    params = [s.name for s in step.port("params").signals]
    assert [(out[a], params[b], params[c]) for a, b, c in SOURCE] == \
        [(f"j{j}_tau_F_hat", f"j{j}_gear", f"j{j}_u_max") for j in (1, 2)]
