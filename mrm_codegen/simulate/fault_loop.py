"""The compiled closed loop with one injected fault, the controller called through its degraded mode.

This is the loop of :mod:`mrm_codegen.simulate.c_loop` — the same compiled file — with its fault hook given a
fault and a degraded-mode state: the controller is the generated library called through ``mrm_aci_step_degraded``
(or ``mrm_f32_aci_step_degraded``), so a rejected sample gives the degraded-mode torque of the spec
(``backends/degraded.py``). The fault acts between the sensors and the controller on the samples of its mask
(:meth:`~mrm_codegen.simulate.faults.Fault.mask`): the faulted measurement is what the generated step
receives. With no fault the loop is the normal loop (a test checks that the logs agree exactly).

Besides the logs the loop counts, over *every* sample (not only the logged ones), what reached the plant:
non-finite commands and the largest |u_i|, the non-OK statuses and the missed periods.
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass

import numpy as np

from mrm_codegen.backends.c import harness
from mrm_codegen.pipeline.build import controller_functions
from mrm_codegen.plant import PlantStructure
from mrm_codegen.simulate.c_loop import compiled_loop, initial_state, library_defaults, run_inputs
from mrm_codegen.simulate.divergence import KIND_INIT, Divergence
from mrm_codegen.simulate.faults import Fault
from mrm_codegen.simulate.generated import LibraryValues
from mrm_codegen.simulate.scenario import Scenario
from mrm_codegen.symbolic.layout import Structure

#: the loop's fault-hook operation of each fault kind (:data:`mrm_codegen.backends.c.harness.FAULT_OPS`;
#: a corrupting fault sets the step's parameter c_loop.CORRUPTED_PARAM to NaN)
OPS = {None: "none", "jump": "add", "stuck": "hold", "dropout": "set", "nan": "set", "out_of_range": "set",
       "missed_period": "miss", "step_errors": "corrupt"}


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


def compiled_fault_loop(st: Structure, ps: PlantStructure, values: LibraryValues, precision: str
                        ) -> harness.Loop:
    """The proposed method's compiled loop (:func:`~mrm_codegen.simulate.c_loop.compiled_loop`: one loop
    serves the plain and the faulted runs)."""
    return compiled_loop(st, ps, "proposed", values, precision)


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


def run_fault(s: Scenario, fault: Fault | None, mask: np.ndarray | None, log_every: int = 4,
              precision: str = "double", params: np.ndarray | None = None) -> FaultLog:
    """One run of the proposed controller with ``fault`` on the samples of ``mask`` (None: no fault).
    ``params``: the controller parameters the step is given at run time (default the scenario's, which are
    also the library's compiled defaults); other values run on the same compiled library, e.g. the
    scenario's parameters moved by a few ulp (``tests/simulate/test_faults.py``)."""
    if s.method != "proposed":
        raise ValueError("fault runs use the proposed controller (the generated library)")
    f = compiled_fault_loop(s.st, s.ps, library_defaults(s), precision)
    n, K = s.st.n, s.K
    meas_names = [g.name for g in controller_functions(s.st, "proposed")[1].port("meas").signals]
    n_log = (K + log_every - 1) // log_every
    state = initial_state(s)
    logs = {"u": np.zeros((n_log, n)), "meas": np.zeros((n_log, len(meas_names))),
            "status": np.zeros(n_log, dtype=np.int64), "x": np.zeros((n_log, len(state["x"]))),
            "ref": np.zeros((n_log, 3 * n))}
    stats = np.zeros(3 + n)
    if params is not None and len(params) != len(s.ctrl_params):
        raise ValueError(f"params: {len(params)} values for {len(s.ctrl_params)} controller parameters")
    fail = np.zeros(2, dtype=np.int64)
    fail_io = np.zeros(len(meas_names) + 3 * n + len(state["x"]))
    elem = 0 if fault is None or fault.signal is None else meas_names.index(f"j{fault.joint + 1}_{fault.signal}")
    bad = f(k0=0, k1=K, **run_inputs(s, params), **state, dg=ctypes.create_string_buffer(f.dg_size),
            op=harness.FAULT_OPS[OPS[None if fault is None else fault.kind]], elem=elem,
            value=0.0 if fault is None else op_value(s, fault),
            mask=None if mask is None else np.ascontiguousarray(mask, dtype=np.int64), log_every=log_every,
            **{f"log_{k}": v for k, v in logs.items()}, log_diag=None, log_state=None, log_truth=None,
            stats=stats, fail=fail, fail_io=fail_io)
    log_u, log_meas, log_status, log_x, log_ref = (logs[k] for k in ("u", "meas", "status", "x", "ref"))
    names = s.ps.state_names()
    q = log_x[:, [names.index(f"j{i + 1}_q") for i in range(n)]]
    diverged = None
    if bad >= 0:
        what = "controller init failed" if fail[0] == KIND_INIT else "plant state not finite"
        diverged = Divergence("proposed", bad * s.T, None, what)
        n_ok = bad // log_every
        q, log_ref, log_u = q[:n_ok], log_ref[:n_ok], log_u[:n_ok]
        log_meas, log_status = log_meas[:n_ok], log_status[:n_ok]
    t = np.arange(len(q)) * log_every * s.T
    return FaultLog(t=t, e=q - log_ref[:, 0::3], u=log_u, meas=log_meas, status=log_status,
                    nonfinite_u=int(stats[0]), non_ok=int(stats[1]), missed=int(stats[2]),
                    max_abs_u=stats[3:].copy(), diverged=diverged)
