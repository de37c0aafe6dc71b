"""The compiled closed loop: one scenario through plant, sensors, reference, controller and the zero-order hold in C.

The loop file is the C back end's (:mod:`mrm_codegen.backends.c.harness`: one loop template, the same sequence
as :mod:`mrm_codegen.simulate.python_loop`, around functions printed from their IR); this module says what it is
built from — the plant of the scenario's structure, the method's controller (:mod:`.generated`: the generated
library in either precision, ``precision="single"`` the float32 library ``mrm_f32_*`` with the plant and loop
still double; or the baseline's functions) — and runs it. The library is compiled once per structure and cached
by content hash (:func:`mrm_codegen.backends.toolchain.compile_shared`); numbers (gains, plant parameters,
pulses) are run-time arguments. Every elementary function is a deterministic kernel and the build has no FMA
contraction (:data:`~mrm_codegen.backends.c.harness.SIM_FLAGS`), so the trajectory has the same bits on every
machine (docs/simulation.md, "Deterministic math"). The loop is resumable (``k0``…``k1``) so a progress bar can
follow it, and ctypes releases the GIL during the call, so scenarios run in parallel threads.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cache

import numpy as np

from mrm_codegen.backends.c import STATUS_CODES, harness
from mrm_codegen.backends.c.harness import SIM_FLAGS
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
from mrm_codegen.simulate.generated import SIM_MATH_RECORD, LibraryValues, controller_c, controller_numpy
from mrm_codegen.simulate.log import SimulationLog
from mrm_codegen.simulate.python_loop import assemble_log
from mrm_codegen.simulate.reference import build_reference
from mrm_codegen.simulate.scenario import Scenario
from mrm_codegen.symbolic.layout import Structure

#: the parameter a corrupting fault (``step_errors``) sets to NaN in the step's copy of params (ERR_PARAMS)
CORRUPTED_PARAM = "T"


def loop_sources(st: Structure, ps: PlantStructure, method: str, values: LibraryValues,
                 precision: Precision | str = Precision.DOUBLE) -> dict[str, str]:
    """The loop's files: the generated library (proposed method) and ``sim.c``, the C back end's loop
    (:func:`mrm_codegen.backends.c.harness.loop_source`) around the plant and the controller."""
    precision = Precision.parse(precision, "precision")
    init, step = controller_functions(st, method)
    files, cores = controller_c(st, method, values, precision)
    what = "" if precision.is_default else f" in {precision} precision"
    head = (f"{method} controller{what} ({'+'.join(st.ablations) or 'full'}), {ps.level} plant, "
            f"{'quantised' if ps.quantised else 'ideal'} sensors")
    sim = harness.loop_source(head, plant_functions(ps), init, step,
                              library=precision if method == "proposed" else None, cores=cores,
                              corrupt=CORRUPTED_PARAM)
    return {**files, "sim.c": sim}


@cache
def plant_functions(ps: PlantStructure) -> harness.Emitted:
    """The plant, sensor and reference functions in C: they depend on the plant's structure only, so one
    emission serves every method, ablation and precision of a run (building and lowering them is the largest
    part of a simulate's set-up cost, docs/benchmarks.md)."""
    def build() -> str:
        fns = {"plant_rk4": build_rk4(ps), "plant_outputs": build_outputs(ps), "plant_sensors": build_sensors(ps),
               "reference": build_reference(ps.n)}
        return harness.emit_functions(fns).to_json()

    # and kept on disk: a new process (each verify, simulate, tune worker) would spend seconds rebuilding it
    return harness.Emitted.from_json(cached_text("sim-plant", repr(ps), build))


@cache
def truth_slots(ps: PlantStructure) -> dict[str, list[int]]:
    """Where each joint's value of each field of :data:`~mrm_codegen.plant.model.TRUTH_FIELDS` sits in the plant's
    truth output, found by its signal name ``j<i>_<field>`` (the C loop finds tau_J the same way)."""
    sig = plant_functions(ps).signatures["plant_outputs"]
    names = sig.signals(sig.outputs[0][0])
    return {f: [names.index(f"j{i + 1}_{f}") for i in range(ps.n)] for f in TRUTH_FIELDS}


@cache
def compiled_loop(st: Structure, ps: PlantStructure, method: str, values: LibraryValues,
                  precision: Precision | str = Precision.DOUBLE) -> harness.Loop:
    """The compiled loop of ``method`` (the plain runs and, for the proposed method, the fault runs)."""
    precision = Precision.parse(precision, "precision")
    tag = f"mrm_sim_{method}_{ps.level}" + ("" if precision.is_default else f"_{precision}")
    return harness.Loop(compile_shared(loop_sources(st, ps, method, values, precision), tag, flags=SIM_FLAGS))


def library_defaults(s: Scenario) -> LibraryValues:
    """The values printed into the generated library: the params initializer (the spec's values, also when
    ``make_scenario(edit_params=...)`` changed the run's) and the degraded rule (proposed method only; the run
    itself passes its parameters at run time, so other methods compile once per structure, and an edited run
    shares the unedited run's library)."""
    if s.method != "proposed":
        return LibraryValues((), None)
    return LibraryValues(s.library_params or tuple(float(v) for v in s.ctrl_params), degraded_rule(s.spec))


def run_inputs(s: Scenario, cparams: np.ndarray | None = None) -> dict[str, object]:
    """The scenario's run-time inputs of ``mrm_sim_run`` by name (``cparams``: the controller's parameters,
    default the scenario's)."""
    def f64(a: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(a, dtype=np.float64)

    return {"n_sub": s.n_sub, "T": s.T, "h": s.h, "cparams": f64(s.ctrl_params if cparams is None else cparams),
            "pparams": f64(s.plant_params), "rparams": f64(s.ref_params), "pulse_table": f64(s.pulse_table),
            "pulse_index": np.ascontiguousarray(s.pulse_index, dtype=np.int64),
            "noise": None if s.noise is None else f64(s.noise)}


def initial_state(s: Scenario) -> dict[str, np.ndarray]:
    """The loop's in/out state at t = 0 by name: plant state, tau_J, held command, controller state (written
    by init), truth (tau_J in its slots)."""
    tau_J = s.tau_J0.astype(float).copy()
    slots = truth_slots(s.ps)
    truth = np.zeros(sum(len(v) for v in slots.values()))
    truth[slots["tau_J"]] = tau_J
    return {"x": s.x0.astype(float).copy(), "tau_J": tau_J, "u_held": s.u_hold0.astype(float).copy(),
            "c": np.zeros(controller_functions(s.st, s.method)[1].port("state").size), "truth": truth}


def run_c(s: Scenario, log_every: int = 1, chunk: int | None = None,
          progress: Callable[[int], None] | None = None, precision: Precision | str = Precision.DOUBLE
          ) -> SimulationLog:
    """One scenario through the compiled loop; ``chunk`` samples per call (progress granularity);
    ``precision`` of the generated controller library ("double" or "single")."""
    f = compiled_loop(s.st, s.ps, s.method, library_defaults(s), precision)
    init, step = controller_functions(s.st, s.method)
    n, K = s.st.n, s.K
    n_log = (K + log_every - 1) // log_every
    state = initial_state(s)
    x, c = state["x"], state["c"]
    logs = {"u": np.zeros((n_log, n)), "diag": np.zeros((n_log, step.port("diag").size)),
            "state": np.zeros((n_log, step.port("state").size)), "x": np.zeros((n_log, len(x))),
            "ref": np.zeros((n_log, 3 * n)), "truth": np.zeros((n_log, len(state["truth"])))}
    fail = np.zeros(2, dtype=np.int64)
    fail_io = np.zeros(step.port("meas").size + step.port("ref").size + len(x))
    # the plain run: no degraded mode, no fault
    args = {**run_inputs(s), **state, "dg": None, "op": harness.FAULT_OPS["none"], "elem": 0, "value": 0.0,
            "mask": None, "log_every": log_every, **{f"log_{k}": v for k, v in logs.items()}, "log_meas": None,
            "log_status": None, "stats": None, "fail": fail, "fail_io": fail_io}
    step_k = chunk or K
    for k0 in range(0, K, step_k):
        k1 = min(K, k0 + step_k)
        bad = f(k0=k0, k1=k1, **args)
        if bad >= 0:
            raise SimulationDiverged(_divergence(s, bad, int(fail[0]), int(fail[1]), fail_io, x, c,
                                                 state["u_held"]))
        if progress is not None:
            progress(k1 - k0)
    tr = logs.pop("truth")
    for name, at in truth_slots(s.ps).items():
        logs[name] = tr[:, at]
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
