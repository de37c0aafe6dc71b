"""The compiled closed loop with one injected fault, the controller called through its degraded mode.

The plant, sensors and reference are :func:`mrm_codegen.simulate.c_loop.plant_c` (the same C as the normal
loop); the controller is the generated library of :func:`~mrm_codegen.simulate.generated.controller_c`
called through ``mrm_aci_step_degraded`` (or ``mrm_f32_aci_step_degraded``), so a rejected sample gives
the degraded-mode torque of the spec (``backends/degraded.py``). The fault acts between the sensors and the
controller on the samples of its mask (:meth:`~mrm_codegen.simulate.faults.Fault.mask`): the faulted
measurement is what the generated step receives. With no fault the loop is the normal loop (a test
checks that the logs agree exactly).

Besides the logs the loop counts, over *every* sample (not only the logged ones), what reached the plant:
non-finite commands and the largest |u_i|, the non-OK statuses and the missed periods.
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache

import numpy as np

from mrm_codegen.backends.toolchain import compile_shared
from mrm_codegen.pipeline.build import controller_functions
from mrm_codegen.plant import PlantStructure
from mrm_codegen.plant.model import TRUTH_FIELDS
from mrm_codegen.simulate.c_loop import library_defaults, plant_c
from mrm_codegen.simulate.divergence import Divergence
from mrm_codegen.simulate.faults import SIGNALS, Fault
from mrm_codegen.simulate.generated import F32_BOUNDARY, SIM_FLAGS, LibraryValues, controller_c
from mrm_codegen.simulate.scenario import Scenario
from mrm_codegen.symbolic.layout import Structure

#: C op of each fault kind (FAULT_LOOP)
OPS = {None: 0, "jump": 1, "stuck": 2, "dropout": 3, "nan": 3, "out_of_range": 3, "missed_period": 4,
       "step_errors": 5}

#: the controller glue over the degraded-mode flat API; ``corrupt`` makes the parameters the step sees
#: invalid (a NaN in T), the cause of a burst of step errors. The degraded struct lives in a caller
#: buffer so the loop stays free of mutable globals.
GLUE = {"double": r"""
#include "mrm_aci.h"
static int ctrl_init(const double* meas, const double* ref, const double* params, double* state, void* dg)
{
    mrm_degraded_init((mrm_degraded*)dg);
    return mrm_aci_init((const mrm_params*)params, (const mrm_meas*)meas, (const mrm_ref*)ref, (mrm_state*)state);
}
static int ctrl_step(double* state, const double* meas, const double* ref, const double* params, int corrupt,
                     void* dg, double* u)
{
    mrm_params p;
    mrm_output out;
    memcpy(p.v, params, sizeof p.v);
    if (corrupt) p.v[0] = NAN;
    const int status = mrm_aci_step_degraded(&p, (mrm_state*)state, (const mrm_meas*)meas, (const mrm_ref*)ref,
                                             (mrm_degraded*)dg, &out);
    memcpy(u, out.v, sizeof(double) * N);
    return status;
}
long mrm_fault_dg_size(void) { return (long)sizeof(mrm_degraded); }
""", "single": F32_BOUNDARY + r"""
static int ctrl_init(const double* meas, const double* ref, const double* params, double* state, void* dg)
{
    mrm_f32_params p;
    mrm_f32_meas m;
    mrm_f32_ref r;
    mrm_f32_state s;
    to_f32(p.v, params, MRM_F32_N_PARAMS);
    to_f32(m.v, meas, MRM_F32_N_MEAS);
    to_f32(r.v, ref, MRM_F32_N_REF);
    mrm_f32_degraded_init((mrm_f32_degraded*)dg);
    const int status = mrm_f32_aci_init(&p, &m, &r, &s);
    to_f64(state, s.v, MRM_F32_N_STATE);
    return status;
}
static int ctrl_step(double* state, const double* meas, const double* ref, const double* params, int corrupt,
                     void* dg, double* u)
{
    mrm_f32_params p;
    mrm_f32_meas m;
    mrm_f32_ref r;
    mrm_f32_state s;
    mrm_f32_output out;
    to_f32(p.v, params, MRM_F32_N_PARAMS);
    to_f32(m.v, meas, MRM_F32_N_MEAS);
    to_f32(r.v, ref, MRM_F32_N_REF);
    to_f32(s.v, state, MRM_F32_N_STATE);
    if (corrupt) p.v[0] = NAN;
    const int status = mrm_f32_aci_step_degraded(&p, &s, &m, &r, (mrm_f32_degraded*)dg, &out);
    to_f64(state, s.v, MRM_F32_N_STATE);
    to_f64(u, out.v, N);
    return status;
}
long mrm_fault_dg_size(void) { return (long)sizeof(mrm_f32_degraded); }
"""}

FAULT_LOOP = r"""
/* The zero-order-hold loop of c_loop.py with one fault between the sensors and the controller, samples
 * 0 <= k < K (one call). op: 0 none, 1 meas[elem] += value, 2 meas[elem] held at its first hit value,
 * 3 meas[elem] = value (NaN or a finite reading), 4 the controller skips the period, 5 the step sees
 * corrupted parameters; on the samples with mask[k] = 1. Returns -1, or the sample at which the plant
 * state stopped being finite. stats = {non-finite u, non-OK statuses, missed periods, max |u_1..n|}. */
long mrm_fault_run(long K, long n_sub, double T, double h,
                   const double* cparams, const double* pparams, const double* rparams,
                   const double* pulse_table, const long* pulse_index, const double* noise,
                   long op, long elem, double value, const long* mask,
                   double* x, double* tau_J, double* u_held, double* c, double* truth, void* dg,
                   long log_every, double* log_u, double* log_meas, long* log_status, double* log_x,
                   double* log_ref, double* stats)
{
    double meas[N_MEAS], ref[N_REF], u[N], tt[2];
    static const double zero_noise[N] = {0};
    double stuck = 0.0;
    int was_hit = 0;
    for (int i = 0; i < 3 + N; ++i) stats[i] = 0.0;
    for (long k = 0; k < K; ++k) {
        const double tk = (double)k * T;
        plant_sensors(x, tau_J, u_held, noise ? noise + k * N : zero_noise, pparams, meas);
        tt[0] = tk;
        reference(tt, rparams, ref);
        const int hit = mask[k] != 0;
        if (hit && !was_hit) stuck = meas[elem];
        was_hit = hit;
        if (hit && op == 1) meas[elem] += value;
        if (hit && op == 2) meas[elem] = stuck;
        if (hit && op == 3) meas[elem] = value;
        int status;
        if (k == 0) {
            status = ctrl_init(meas, ref, cparams, c, dg);
            if (status != 0) return 0;
        }
        if (hit && op == 4) {
            status = -1;  /* no step: the command of the last period stays on the motor */
            for (int i = 0; i < N; ++i) u[i] = u_held[i];
            stats[2] += 1.0;
        } else {
            status = ctrl_step(c, meas, ref, cparams, hit && op == 5, dg, u);
            if (status != 0) stats[1] += 1.0;
        }
        for (int i = 0; i < N; ++i) {
            if (!isfinite(u[i])) stats[0] += 1.0;
            else if (fabs(u[i]) > stats[3 + i]) stats[3 + i] = fabs(u[i]);
        }
        if (k % log_every == 0) {
            const long j = k / log_every;
            memcpy(log_u + j * N, u, sizeof u);
            memcpy(log_meas + j * N_MEAS, meas, sizeof meas);
            log_status[j] = status;
            memcpy(log_x + j * N_X, x, sizeof(double) * N_X);
            memcpy(log_ref + j * N_REF, ref, sizeof ref);
        }
        const double* pulse = pulse_table + pulse_index[k] * N_PULSE;
        for (long s = 0; s < n_sub; ++s) {
            tt[0] = tk + (double)s * h;
            tt[1] = h;
            plant_rk4(x, u, tt, pulse, pparams, x);
        }
        tt[0] = (double)(k + 1) * T;
        plant_outputs(x, u, tt, pulse, pparams, truth);
        int ok = 1;
        for (int i = 0; i < N; ++i) {
            tau_J[i] = truth[i * N_TRUTH_FIELDS];
            u_held[i] = u[i];
        }
        for (int i = 0; i < N_X; ++i) ok &= isfinite(x[i]);
        if (!ok) return k;
    }
    return -1;
}
"""


@dataclass(frozen=True)
class FaultLog:
    """Logged samples of a faulted run (every ``log_every``-th) and the every-sample counts."""

    t: np.ndarray
    e: np.ndarray  # (n_log, n) true position error q - q_d [rad]
    u: np.ndarray  # (n_log, n) command applied to the plant [Nm]
    meas: np.ndarray  # (n_log, N_MEAS) what the controller received (faulted)
    status: np.ndarray  # (n_log,) status of the step, -1 on a missed period
    nonfinite_u: int
    non_ok: int
    missed: int
    max_abs_u: np.ndarray  # (n,) over every sample
    diverged: Divergence | None = None


_D = ctypes.POINTER(ctypes.c_double)
_L = ctypes.POINTER(ctypes.c_long)


@cache
def compiled_fault_loop(st: Structure, ps: PlantStructure, values: LibraryValues, precision: str) -> Callable:
    extra, _ = controller_c(st, "proposed", values, precision)
    src = {**extra, "sim.c": plant_c(st, ps, "proposed", precision) + GLUE[precision] + FAULT_LOOP}
    lib = ctypes.CDLL(str(compile_shared(src, f"mrm_fault_{ps.level}_{precision}", flags=SIM_FLAGS)))
    f = lib.mrm_fault_run
    f.restype = ctypes.c_long
    f.argtypes = ([ctypes.c_long] * 2 + [ctypes.c_double] * 2 + [_D] * 4 + [_L, _D] + [ctypes.c_long] * 2
                  + [ctypes.c_double, _L] + [_D] * 5 + [ctypes.c_void_p] + [ctypes.c_long] + [_D] * 2 + [_L]
                  + [_D] * 3)
    lib.mrm_fault_dg_size.restype = ctypes.c_long
    f.dg_size = int(lib.mrm_fault_dg_size())
    f._lib = lib
    return f


def op_value(s: Scenario, fault: Fault) -> float:
    """The number the C op uses: a jump in SI (counts times the encoder's resolution), the reading of
    out_of_range, NaN for a dropout or NaN reading."""
    if fault.kind == "jump":
        sens = s.spec.plant.sensors
        res = 2 * math.pi / 2**sens.link_bits if fault.signal == "q_link" else \
            2 * math.pi / (sens.motor_lines * sens.quadrature)
        return float(fault.counts) * res
    if fault.kind == "out_of_range":
        return float(fault.value)
    return math.nan if fault.kind in ("dropout", "nan") else 0.0


def _p(a: np.ndarray | None):
    if a is None:
        return None
    return a.ctypes.data_as(_L if a.dtype == np.int64 else _D)


def run_fault(s: Scenario, fault: Fault | None, mask: np.ndarray | None, log_every: int = 4,
              precision: str = "double", params: np.ndarray | None = None) -> FaultLog:
    """One run of the proposed controller with ``fault`` on the samples of ``mask`` (None: no fault).
    ``params``: the controller parameters the step is given at run time (default the scenario's, which are
    also the library's compiled defaults); other values run on the same compiled library, e.g. the
    scenario's parameters moved by a few ulp (``tests/test_faults.py``)."""
    if s.method != "proposed":
        raise ValueError("fault runs use the proposed controller (the generated library)")
    f = compiled_fault_loop(s.st, s.ps, library_defaults(s), precision)
    n, K = s.st.n, s.K
    n_meas = 3 * n
    n_log = (K + log_every - 1) // log_every
    x = s.x0.astype(float).copy()
    tau_J = s.tau_J0.astype(float).copy()
    u_held = s.u_hold0.astype(float).copy()
    c = np.zeros(controller_functions(s.st, "proposed")[1].port("state").size)
    truth = np.zeros(len(TRUTH_FIELDS) * n)
    truth[0::len(TRUTH_FIELDS)] = tau_J
    dg = ctypes.create_string_buffer(f.dg_size)
    log_u, log_meas = np.zeros((n_log, n)), np.zeros((n_log, n_meas))
    log_status, log_x, log_ref = np.zeros(n_log, dtype=np.int64), np.zeros((n_log, len(x))), np.zeros((n_log, 3 * n))
    stats = np.zeros(3 + n)
    cparams = s.ctrl_params if params is None else params
    if len(cparams) != len(s.ctrl_params):
        raise ValueError(f"params: {len(cparams)} values for {len(s.ctrl_params)} controller parameters")
    arrays = [np.ascontiguousarray(a, dtype=float) for a in (cparams, s.plant_params, s.ref_params, s.pulse_table)]
    index = np.ascontiguousarray(s.pulse_index, dtype=np.int64)
    noise = None if s.noise is None else np.ascontiguousarray(s.noise, dtype=float)
    m = np.zeros(K, dtype=np.int64) if mask is None else np.ascontiguousarray(mask, dtype=np.int64)
    kind = None if fault is None else fault.kind
    elem = 0 if fault is None or fault.signal is None else 3 * fault.joint + SIGNALS.index(fault.signal)
    value = 0.0 if fault is None else op_value(s, fault)
    bad = f(K, s.n_sub, s.T, s.h, *(_p(a) for a in arrays), _p(index), _p(noise), OPS[kind], elem, value, _p(m),
            _p(x), _p(tau_J), _p(u_held), _p(c), _p(truth), dg, log_every, _p(log_u), _p(log_meas), _p(log_status),
            _p(log_x), _p(log_ref), _p(stats))
    names = s.ps.state_names()
    q = log_x[:, [names.index(f"j{i + 1}_q") for i in range(n)]]
    diverged = None
    if bad >= 0:
        what = "controller init failed" if bad == 0 else "plant state not finite"
        diverged = Divergence("proposed", bad * s.T, None, what)
        n_ok = bad // log_every
        q, log_ref, log_u = q[:n_ok], log_ref[:n_ok], log_u[:n_ok]
        log_meas, log_status = log_meas[:n_ok], log_status[:n_ok]
    t = np.arange(len(q)) * log_every * s.T
    return FaultLog(t=t, e=q - log_ref[:, 0::3], u=log_u, meas=log_meas, status=log_status,
                    nonfinite_u=int(stats[0]), non_ok=int(stats[1]), missed=int(stats[2]),
                    max_abs_u=stats[3:].copy(), diverged=diverged)
