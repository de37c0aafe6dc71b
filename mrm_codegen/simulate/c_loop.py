"""The compiled closed loop: plant, sensors, reference, controller and the zero-order-hold loop in C.

Every model function is printed from its IR by the C backend (:func:`mrm_codegen.backends.c.emit_c_core`);
only the loop (:data:`LOOP_TEMPLATE`, the same sequence as :mod:`mrm_codegen.simulate.python_loop`) is
written here. The controller is the generated library in either precision (``precision="single"``: the
float32 library ``mrm_f32_*``, the plant and loop still double). The library is compiled once per structure
and cached by content hash
(:func:`mrm_codegen.backends.toolchain.compile_shared`); numbers (gains, plant parameters, pulses) are run-time
arguments. Every elementary function is a deterministic kernel and the build has no FMA contraction
(:data:`~mrm_codegen.simulate.generated.SIM_FLAGS`), so the trajectory has the same bits on every machine
(docs/simulation.md, "Deterministic math"). The loop is resumable (``k0``…``k1``) so a progress bar can follow
it, and ctypes releases the GIL during the call, so scenarios run in parallel threads.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable
from functools import cache

import numpy as np

from mrm_codegen.backends.c import STATUS_CODES, emit_c_core, math_kernels
from mrm_codegen.backends.toolchain import cached_text, compile_shared
from mrm_codegen.options import Precision
from mrm_codegen.pipeline.build import controller_functions
from mrm_codegen.pipeline.inputs import degraded_rule
from mrm_codegen.plant import PlantStructure, build_outputs, build_rk4, build_sensors
from mrm_codegen.plant.model import TRUTH_FIELDS
from mrm_codegen.simulate.divergence import (
    KIND_INIT,
    KIND_STATE,
    Divergence,
    SimulationDiverged,
    first_joint,
    locate_status,
    status_reason,
)
from mrm_codegen.simulate.generated import (
    SIM_FLAGS,
    SIM_KERNELS,
    SIM_MATH_RECORD,
    SIM_PREFIX,
    LibraryValues,
    controller_c,
    controller_numpy,
)
from mrm_codegen.simulate.log import SimulationLog
from mrm_codegen.simulate.python_loop import assemble_log
from mrm_codegen.simulate.reference import build_reference
from mrm_codegen.simulate.scenario import Scenario
from mrm_codegen.symbolic.layout import Structure

LOOP_TEMPLATE = r"""
/* Zero-order-hold closed loop (docs/plant.md sec. 7), samples k0 <= k < k1. Returns -1 on success, else the first
 * sample k at which the controller reported an error status or the plant or controller state stopped
 * being finite; then fail = {1 init / 2 step / 3 state not finite, status}, fail_io = the sample's meas,
 * ref and plant state x(t_k) (divergence.py locates the joint). In/out: x, tau_J, u_held, c. */
long mrm_sim_run(long k0, long k1, long n_sub, double T, double h,
                 const double* cparams, const double* pparams, const double* rparams,
                 const double* pulse_table, const long* pulse_index, const double* noise,
                 double* x, double* tau_J, double* u_held, double* c, double* truth,
                 long log_every, double* log_u, double* log_diag, double* log_state, double* log_x,
                 double* log_ref, double* log_truth, long* fail, double* fail_io)
{
    double meas[N_MEAS], ref[N_REF], u[N], cn[N_C], diag[N_DIAG], tt[2], x_k[N_X];
    static const double zero_noise[N] = {0};
    for (long k = k0; k < k1; ++k) {
        const double tk = (double)k * T;
        plant_sensors(x, tau_J, u_held, noise ? noise + k * N : zero_noise, pparams, meas);
        tt[0] = tk;
        reference(tt, rparams, ref);
        int status = k == 0 ? ctrl_init(meas, ref, cparams, c) : 0;
        fail[0] = 1;
        if (status == 0) {
            status = ctrl_step(c, meas, ref, cparams, u, cn, diag);
            fail[0] = 2;
        }
        if (status != 0) {
            fail[1] = status;
            memcpy(fail_io, meas, sizeof meas);
            memcpy(fail_io + N_MEAS, ref, sizeof ref);
            memcpy(fail_io + N_MEAS + N_REF, x, sizeof x_k);
            return k;
        }
        if (k % log_every == 0) {
            const long j = k / log_every;
            memcpy(log_u + j * N, u, sizeof u);
            memcpy(log_diag + j * N_DIAG, diag, sizeof diag);
            memcpy(log_state + j * N_C, c, sizeof(double) * N_C);
            memcpy(log_x + j * N_X, x, sizeof(double) * N_X);
            memcpy(log_ref + j * N_REF, ref, sizeof ref);
            memcpy(log_truth + j * N_TRUTH, truth, sizeof(double) * N_TRUTH);
        }
        const double* pulse = pulse_table + pulse_index[k] * N_PULSE;
        memcpy(x_k, x, sizeof x_k);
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
        for (int i = 0; i < N_C; ++i) { c[i] = cn[i]; ok &= isfinite(cn[i]); }
        for (int i = 0; i < N_X; ++i) ok &= isfinite(x[i]);
        if (!ok) {
            fail[0] = 3;
            memcpy(fail_io, meas, sizeof meas);
            memcpy(fail_io + N_MEAS, ref, sizeof ref);
            memcpy(fail_io + N_MEAS + N_REF, x_k, sizeof x_k);
            return k;
        }
    }
    return -1;
}
"""


def loop_sources(st: Structure, ps: PlantStructure, method: str, values: LibraryValues,
                 precision: Precision | str = Precision.DOUBLE) -> dict[str, str]:
    extra, ctrl = controller_c(st, method, values, precision)
    return {**extra, "sim.c": plant_c(st, ps, method, precision, ctrl) + LOOP_TEMPLATE}


def plant_c(st: Structure, ps: PlantStructure, method: str, precision: Precision | str = Precision.DOUBLE,
            controller: str = "") -> str:
    """The loop file's head (sizes), the deterministic math kernels (:data:`SIM_KERNELS`) that the plant, sensor
    and reference functions and ``controller`` (C text, the baseline's functions and glue) call, those functions
    and ``controller``; a loop follows it (this module's loop, or the fault-injection loop of :mod:`.fault_loop`)."""
    init, step = controller_functions(st, method)
    sizes = {"N": ps.n, "N_MEAS": step.port("meas").size, "N_REF": step.port("ref").size,
             "N_C": step.port("state").size,
             "N_DIAG": step.port("diag").size, "N_X": len(ps.state_names()), "N_TRUTH": len(TRUTH_FIELDS) * ps.n,
             "N_TRUTH_FIELDS": len(TRUTH_FIELDS), "N_PULSE": 2 + 2 * ps.n}
    what = "" if Precision.parse(precision, "precision").is_default else f" in {precision} precision"
    head = [f"/* closed-loop simulation: {method} controller{what} ({'+'.join(st.ablations) or 'full'}), "
            f"{ps.level} plant, {'quantised' if ps.quantised else 'ideal'} sensors; generated by mrm-codegen */",
            "#include <math.h>", "#include <string.h>", ""]
    head += [f"#define {k} {v}" for k, v in sizes.items()]
    body = _plant_functions_c(ps) + controller
    kernels = math_kernels.deterministic_source(Precision.DOUBLE, SIM_PREFIX, body)
    return "\n".join([*head, "", *kernels]) + "\n" + body


@cache
def _plant_functions_c(ps: PlantStructure) -> str:
    """The plant, sensor and reference functions in C: they depend on the plant's structure only, so one
    emission serves every method, ablation and precision of a run (building and lowering them is the largest
    part of a simulate's set-up cost, docs/benchmarks.md)."""
    def build() -> str:
        fns = {"plant_rk4": build_rk4(ps), "plant_outputs": build_outputs(ps), "plant_sensors": build_sensors(ps),
               "reference": build_reference(ps.n)}
        return "\n".join(emit_c_core(fn, sym, "double", static=True, kernels=SIM_KERNELS) for sym, fn in fns.items())

    # and kept on disk: a new process (each verify, simulate, tune worker) would spend seconds rebuilding it
    return cached_text("sim-plant-c", repr(ps), build)


_D = ctypes.POINTER(ctypes.c_double)
_L = ctypes.POINTER(ctypes.c_long)


@cache
def compiled_loop(st: Structure, ps: PlantStructure, method: str, values: LibraryValues,
                  precision: Precision | str = Precision.DOUBLE) -> Callable:
    precision = Precision.parse(precision, "precision")
    tag = f"mrm_sim_{method}_{ps.level}" + ("" if precision.is_default else f"_{precision}")
    lib = ctypes.CDLL(str(compile_shared(loop_sources(st, ps, method, values, precision), tag, flags=SIM_FLAGS)))
    f = lib.mrm_sim_run
    f.restype = ctypes.c_long
    f.argtypes = ([ctypes.c_long] * 3 + [ctypes.c_double] * 2 + [_D] * 4 + [_L] + [_D] * 6 + [ctypes.c_long]
                  + [_D] * 6 + [_L, _D])
    f._lib = lib  # keep the library loaded as long as the function lives
    return f


def library_defaults(s: Scenario) -> LibraryValues:
    """The values printed into the generated library: the params initializer (the spec's values, also when
    ``make_scenario(edit_params=...)`` changed the run's) and the degraded rule (proposed method only; the run
    itself passes its parameters at run time, so other methods compile once per structure, and an edited run
    shares the unedited run's library)."""
    if s.method != "proposed":
        return LibraryValues((), None)
    return LibraryValues(s.library_params or tuple(float(v) for v in s.ctrl_params), degraded_rule(s.spec))


def _p(a: np.ndarray | None):
    if a is None:
        return None
    return a.ctypes.data_as(_L if a.dtype == np.int64 else _D)


def run_c(s: Scenario, log_every: int = 1, chunk: int | None = None,
          progress: Callable[[int], None] | None = None, precision: Precision | str = Precision.DOUBLE
          ) -> SimulationLog:
    """One scenario through the compiled loop; ``chunk`` samples per call (progress granularity);
    ``precision`` of the generated controller library ("double" or "single")."""
    f = compiled_loop(s.st, s.ps, s.method, library_defaults(s), precision)
    init, step = controller_functions(s.st, s.method)
    n, K = s.st.n, s.K
    n_log = (K + log_every - 1) // log_every
    x = s.x0.astype(float).copy()
    tau_J = s.tau_J0.astype(float).copy()
    u_held = s.u_hold0.astype(float).copy()
    c = np.zeros(step.port("state").size)
    truth = np.zeros(len(TRUTH_FIELDS) * n)
    truth[0::len(TRUTH_FIELDS)] = tau_J
    logs = {"u": np.zeros((n_log, n)), "diag": np.zeros((n_log, step.port("diag").size)),
            "state": np.zeros((n_log, step.port("state").size)), "x": np.zeros((n_log, len(x))),
            "ref": np.zeros((n_log, 3 * n)), "truth": np.zeros((n_log, len(truth)))}
    arrays = [np.ascontiguousarray(a, dtype=float) for a in (s.ctrl_params, s.plant_params, s.ref_params,
                                                             s.pulse_table)]
    index = np.ascontiguousarray(s.pulse_index, dtype=np.int64)
    noise = None if s.noise is None else np.ascontiguousarray(s.noise, dtype=float)
    fail = np.zeros(2, dtype=np.int64)
    fail_io = np.zeros(step.port("meas").size + step.port("ref").size + len(x))
    step_k = chunk or K
    for k0 in range(0, K, step_k):
        k1 = min(K, k0 + step_k)
        bad = f(k0, k1, s.n_sub, s.T, s.h, *(_p(a) for a in arrays), _p(index), _p(noise), _p(x), _p(tau_J),
                _p(u_held), _p(c), _p(truth), log_every, *(_p(logs[k]) for k in ("u", "diag", "state", "x", "ref",
                                                                                   "truth")), _p(fail), _p(fail_io))
        if bad >= 0:
            raise SimulationDiverged(_divergence(s, bad, int(fail[0]), int(fail[1]), fail_io, x, c, u_held))
        if progress is not None:
            progress(k1 - k0)
    tr = logs.pop("truth")
    for m, name in enumerate(TRUTH_FIELDS):
        logs[name] = tr[:, m::len(TRUTH_FIELDS)]
    log = assemble_log(s, np.arange(n_log) * log_every * s.T, logs, "c", log_every)
    log.settings["math"] = SIM_MATH_RECORD  # verify's report records the run's settings
    return log


def _divergence(s: Scenario, k: int, kind: int, status: int, io: np.ndarray, x: np.ndarray,
                c: np.ndarray, u_k: np.ndarray) -> Divergence:
    """What stopped the loop at sample k (see :mod:`mrm_codegen.simulate.divergence`)."""
    init, step = controller_functions(s.st, s.method)
    names = [[g.name for g in p.signals] for p in step.inputs]  # state, meas, ref, params
    n_meas, n_ref = step.port("meas").size, step.port("ref").size
    meas, ref, x_k = io[:n_meas], io[n_meas:n_meas + n_ref], io[n_meas + n_ref:]
    if kind == KIND_STATE:  # the step from t_k to t_k+1 left a non-finite plant or controller state
        t = (k + 1) * s.T
        if not np.all(np.isfinite(x)):
            j, how = plant_joint(s, k, x_k, u_k)
            return Divergence(s.method, t, j, "plant state not finite" + how)
        return Divergence(s.method, t, first_joint(names[0], c), "controller state not finite")
    np_init, np_step = controller_numpy(s.st, s.method)
    params = np.asarray(s.ctrl_params, dtype=float)[None]
    inputs = [(names[1], meas), (names[2], ref)]
    if kind == KIND_INIT:
        fn, where = init, "init"
        rerun = lambda: np_init(meas[None], ref[None], params)  # noqa: E731 - evaluated only if inputs are finite
    else:
        fn, where = step, "step"
        inputs.append((names[0], c))
        rerun = lambda: np_step(c[None], meas[None], ref[None], params)  # noqa: E731
    j = locate_status(rerun, [[g.name for g in p.signals] for p in fn.outputs], inputs)
    return Divergence(s.method, k * s.T, j, status_reason(status, STATUS_CODES, where))


def plant_joint(s: Scenario, k: int, x_k: np.ndarray, u_k: np.ndarray) -> tuple[int | None, str]:
    """The joint whose plant state failed on [t_k, t_k+1]: the RK4 sub-steps are re-run (the same plant
    IR, in Python) from the finite x(t_k) with the held command; the first sub-step with a non-finite
    value names the joint if only one joint's values are; when the coupling makes several fail at once,
    the one whose state grew most (relative to x(t_k), floor 1 in SI) over the finite sub-steps."""
    from mrm_codegen.simulate.python_loop import plant_python

    rk4 = plant_python(s.ps)[0]
    names = s.ps.state_names()
    u = np.asarray(u_k, dtype=float)
    pulse = np.asarray(s.pulse_table[s.pulse_index[k]], dtype=float)[None]
    pp = np.asarray(s.plant_params, dtype=float)[None]
    xs = [np.asarray(x_k, dtype=float)]
    with np.errstate(all="ignore"):
        for m in range(s.n_sub):
            xs.append(rk4(xs[-1][None], u[None], np.array([[k * s.T + m * s.h, s.h]]), pulse, pp)[0][0])
            if not np.all(np.isfinite(xs[-1])):
                break
    bad = sorted({int(names[i].split("_", 1)[0][1:]) for i in np.flatnonzero(~np.isfinite(xs[-1]))})
    if len(bad) == 1:
        return bad[0], ""
    if not bad:
        return None, " (not reproduced by the Python plant)"
    growth = np.abs(xs[-2] - xs[0]) / np.maximum(np.abs(xs[0]), 1.0)
    per_joint = {j: max(g for g, nm in zip(growth, names, strict=True) if nm.startswith(f"j{j}_")) for j in bad}
    j = max(per_joint, key=per_joint.__getitem__)
    return j, f" (joints {', '.join(map(str, bad))} at once; joint {j} grew fastest)"
