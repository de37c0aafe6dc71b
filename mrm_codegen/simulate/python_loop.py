"""The closed loop in Python, vectorised over a batch of scenarios of the same structure.

Per controller sample k (docs/plant.md §7): measure at t_k, compute u_k, hold it on [t_k, t_k+1) while the
plant takes ``n_sub`` RK4 steps of ``plant.dt``; the torque sensor / P0 encoder see τ_J at t_k+1 with
u_k still held. The compiled path (:mod:`mrm_codegen.simulate.c_loop`) executes the same sequence.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import cache

import numpy as np

from mrm_codegen.backends.casadi import batched
from mrm_codegen.pipeline.build import controller_functions
from mrm_codegen.plant import PlantStructure, build_outputs, build_rk4, build_sensors
from mrm_codegen.plant.model import TRUTH_FIELDS
from mrm_codegen.simulate.log import SimulationLog
from mrm_codegen.simulate.reference import build_reference
from mrm_codegen.simulate.scenario import Scenario
from mrm_codegen.symbolic.baseline import BOUNDARY_LAYER, ST_BOUNDARY_LAYER
from mrm_codegen.symbolic.evaluate import Evaluator
from mrm_codegen.symbolic.layout import Structure


@cache
def plant_python(ps: PlantStructure):
    """The plant's RK4 step, outputs and sensors and the reference, evaluated by CasADi from their IR."""
    return (batched(build_rk4(ps)), batched(build_outputs(ps)), batched(build_sensors(ps)),
            batched(build_reference(ps.n)))


@cache
def controller_python(st: Structure, method: str, impl: str):
    init, step = controller_functions(st, method)
    if impl == "symbolic":
        return Evaluator(init), Evaluator(step)
    if impl == "numpy":
        from mrm_codegen.simulate.generated import controller_numpy

        return controller_numpy(st, method)
    raise ValueError(impl)


def run_python(scens: Sequence[Scenario], controller_impl: str = "numpy", log_every: int = 1,
               progress: Callable[[int], None] | None = None,
               record: list[tuple[np.ndarray, np.ndarray]] | None = None) -> list[SimulationLog]:
    """``record``, when given, receives the controller's inputs (meas, ref) of every sample, each of
    shape (batch, size) (:mod:`mrm_codegen.simulate.record`)."""
    s0 = scens[0]
    for s in scens:
        if (s.st, s.ps, s.method, s.K, s.n_sub, s.T, s.h) != (s0.st, s0.ps, s0.method, s0.K, s0.n_sub, s0.T, s0.h):
            raise ValueError("a batch must share structure, method and timing")
    B, K, n, T, h = len(scens), s0.K, s0.st.n, s0.T, s0.h
    rk4, outputs, sensors, reference = plant_python(s0.ps)
    init, step = controller_python(s0.st, s0.method, controller_impl)
    X = np.stack([s.x0 for s in scens])
    tau_J = np.stack([s.tau_J0 for s in scens])
    u_held = np.stack([s.u_hold0 for s in scens])
    CP = np.stack([s.ctrl_params for s in scens])
    PP = np.stack([s.plant_params for s in scens])
    RP = np.stack([s.ref_params for s in scens])
    R = max(len(s.pulse_table) for s in scens)
    table = np.zeros((B, R, s0.pulse_table.shape[1]))
    table[:, :, 1] = 1.0
    for b, s in enumerate(scens):
        table[b, : len(s.pulse_table)] = s.pulse_table
    index = np.stack([s.pulse_index for s in scens])
    noise = np.stack([s.noise if s.noise is not None else np.zeros((K, n)) for s in scens])
    rows = np.arange(B)
    truth = {"tau_J": tau_J.copy(), "qdd": np.zeros((B, n)), "d_c": np.zeros((B, n)), "tau_ext": np.zeros((B, n))}
    init_fn, step_fn = controller_functions(s0.st, s0.method)
    n_log = (K + log_every - 1) // log_every
    lg = {name: np.zeros((B, n_log, size)) for name, size in (
        ("u", n), ("diag", step_fn.port("diag").size), ("state", step_fn.port("state").size), ("x", X.shape[1]),
        ("ref", 3 * n), *((f, n) for f in TRUTH_FIELDS))}
    t_log = np.arange(n_log) * log_every * T
    C = None
    for k in range(K):
        tk = k * T
        meas = sensors(X, tau_J, u_held, noise[:, k], PP)[0]
        ref = reference(np.full((B, 1), tk), RP)[0]
        if C is None:
            C = init(meas, ref, CP)[0]
        u, C_next, diag = step(C, meas, ref, CP)
        if record is not None:
            record.append((np.array(meas), np.array(ref)))
        if k % log_every == 0:
            j = k // log_every
            lg["u"][:, j], lg["diag"][:, j], lg["state"][:, j], lg["x"][:, j], lg["ref"][:, j] = u, diag, C, X, ref
            for f in TRUTH_FIELDS:
                lg[f][:, j] = truth[f]
        pulse = table[rows, index[:, k]]
        for s in range(s0.n_sub):
            X = rk4(X, u, np.tile([tk + s * h, h], (B, 1)), pulse, PP)[0]
        out = outputs(X, u, np.tile([(k + 1) * T, h], (B, 1)), pulse, PP)[0]
        for m, f in enumerate(TRUTH_FIELDS):
            truth[f] = out[:, m::len(TRUTH_FIELDS)]
        tau_J, u_held, C = truth["tau_J"], u, C_next
        if progress is not None:
            progress(1)
    return [assemble_log(s, t_log, {k_: v[b] for k_, v in lg.items()}, controller_impl, log_every)
            for b, s in enumerate(scens)]


def assemble_log(s: Scenario, t: np.ndarray, lg: dict[str, np.ndarray], impl: str, log_every: int) -> SimulationLog:
    init_fn, step_fn = controller_functions(s.st, s.method)
    n = s.st.n
    names = s.ps.state_names()
    qi = [names.index(f"j{i + 1}_q") for i in range(n)]
    qdi = [names.index(f"j{i + 1}_qd") for i in range(n)]
    return SimulationLog(
        t=t, u=lg["u"], diag=lg["diag"], diag_names=[g.name for g in step_fn.port("diag").signals],
        state=lg["state"], state_names=[g.name for g in step_fn.port("state").signals],
        q=lg["x"][:, qi], qd=lg["x"][:, qdi], qdd=lg["qdd"], tau_J=lg["tau_J"], d_c=lg["d_c"], tau_ext=lg["tau_ext"],
        q_d=lg["ref"][:, 0::3], qd_d=lg["ref"][:, 1::3],
        collisions=[(p.t0, p.duration, p.joint, p.amplitude) for p in s.pulses],
        settings=settings_of(s, impl, log_every),
        reference_amplitude=np.array(s.ref_params[1::2], dtype=float),  # (omega, A_1, offset_1, A_2, ...)
    )


def settings_of(s: Scenario, impl: str, log_every: int) -> dict:
    c = s.spec.plant.collisions
    return {
        "method": s.method, "ablations": list(s.ablations), "controller_impl": impl, "duration_s": s.duration,
        "controller_period_s": s.T, "plant_dt_s": s.h, "plant_integrator": "RK4 (fixed step)",
        "zero_order_hold": True, "plant_level": s.ps.level, "quantised_sensors": s.ps.quantised,
        "collision_mode": c.mode, "seed": s.seed, "n_collisions": len(s.pulses), "log_every": log_every,
        "B": [1.0 / (s.spec.model.motor_inertia[i] * s.spec.model.gear[i]) for i in range(s.st.n)],
        "baseline_k_r_Nm": None if s.method != "baseline" or s.baseline_gains is None else list(s.baseline_gains),
        "baseline_phi_b_rad_s": None if s.method != "baseline" else BOUNDARY_LAYER,
        **({"super_twisting_k1_k2": list(s.baseline_gains or ()), "super_twisting_phi_rad_s": ST_BOUNDARY_LAYER}
           if s.method == "super_twisting" else {}),
    }
