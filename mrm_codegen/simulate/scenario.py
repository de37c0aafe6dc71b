"""One closed-loop experiment, fully numeric: the controller and plant structures, their parameter
vectors, the collision schedule, the timing and the initial state (docs/plant.md §7, §8).

``make_scenario(..., edit_params=f)`` runs other parameter vectors than the spec's: ``f(kind, names, values)``
is called once with ``kind = "controller"`` (the method's ``params`` port) and once with ``kind = "plant"``
(:func:`mrm_codegen.plant.plant_param_values`), ``names`` the element names of that vector and ``values`` a
copy of the spec's values, and returns the vector to run (same length, finite). It exists to run what another
machine could compute (a least-squares w_c0 or a libm value a few ulp off, docs/simulation.md "Bounds over
perturbations"); the generated library's printed initializer keeps the spec's values
(``Scenario.library_params``), so an edited run shares the compiled library of the unedited one.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import cache

import numpy as np

from mrm_codegen.backends.pyfunc import compile_python
from mrm_codegen.errors import UserError
from mrm_codegen.pipeline.build import METHODS, controller_functions
from mrm_codegen.plant import PlantStructure, build_gravity, plant_param_values
from mrm_codegen.plant import collisions as col
from mrm_codegen.plant.layout import plant_param_layout
from mrm_codegen.simulate.reference import reference_param_values
from mrm_codegen.spec.relations import plant_substeps
from mrm_codegen.spec.schema import Spec
from mrm_codegen.symbolic import baseline
from mrm_codegen.symbolic.layout import ABLATIONS, Structure
from mrm_codegen.symbolic.parameters import param_values


@dataclass(frozen=True)
class Scenario:
    spec: Spec
    method: str
    ablations: tuple[str, ...]
    st: Structure
    ps: PlantStructure
    T: float
    h: float
    n_sub: int
    K: int
    seed: int
    ctrl_params: np.ndarray
    plant_params: np.ndarray
    ref_params: np.ndarray
    pulses: tuple[col.Pulse, ...]
    pulse_table: np.ndarray  # (1 + n_pulses, 2 + 2n)
    pulse_index: np.ndarray  # (K,) row of pulse_table active on [t_k, t_k+1]
    noise: np.ndarray | None  # (K, n) motor-torque noise or None
    x0: np.ndarray
    tau_J0: np.ndarray
    u_hold0: np.ndarray
    baseline_gains: tuple[float, ...] | None
    #: the controller parameters as the spec gives them (the generated library's initializer); equal to
    #: ``ctrl_params`` unless ``edit_params`` changed it
    library_params: tuple[float, ...] = ()

    @property
    def duration(self) -> float:
        return self.K * self.T


@cache
def _gravity(ps: PlantStructure):
    return compile_python(build_gravity(ps))


def timing(spec: Spec, duration: float | None) -> tuple[float, float, int, int]:
    """(T, h, n_sub, K): controller period, RK4 step, RK4 steps per period, number of samples."""
    T, h = spec.controller.sample_period, spec.plant.dt
    n_sub = plant_substeps(T, h)  # the loader's rule: a loaded spec always has one
    if n_sub is None:
        raise ValueError(f"plant.dt = {h} does not divide controller.sample_period = {T} (spec not validated)")
    dur = spec.reference.duration if duration is None else duration
    if not (isinstance(dur, int | float) and math.isfinite(dur) and dur > 0):
        raise UserError(f"duration = {duration!r}: expected a positive number of seconds")
    K = max(1, round(dur / T))
    return T, h, n_sub, K


def _draws(spec: Spec, K: int, T: float, seed: int | None):
    """What the collision seed draws: (seed, pulses, pulse table, active row per sample, torque noise)."""
    n = spec.n
    seed_ = spec.plant.collisions.seed if seed is None else int(seed)
    pulses = col.schedule(spec.plant.collisions, n, K * T, seed_)
    table = col.pulse_rows(pulses, n, spec.plant.collisions.mode)
    tk = np.arange(K) * T
    index = col.active_row(pulses, tk, tk + T)
    std = spec.plant.sensors.torque_noise
    noise = np.random.default_rng([seed_, 7]).normal(0.0, std, (K, n)) if std > 0 else None
    return seed_, tuple(pulses), table, index, noise


def reseeded(s: Scenario, seed: int) -> Scenario:
    """The same scenario (method, gains, edited parameters, timing, initial state) with the collision
    schedule and torque noise of another seed: ``make_scenario(..., seed=seed)`` with everything else as
    ``s`` was built (``simulate --seeds``)."""
    seed_, pulses, table, index, noise = _draws(s.spec, s.K, s.T, seed)
    return replace(s, seed=seed_, pulses=pulses, pulse_table=table, pulse_index=index, noise=noise)


#: ``edit_params(kind, names, values) -> values``: the parameter vector to run instead of the spec's (module
#: docstring); ``kind`` is "controller" or "plant"
ParamEdit = Callable[[str, tuple[str, ...], np.ndarray], np.ndarray]


def _edited(edit: ParamEdit, kind: str, names: tuple[str, ...], values: np.ndarray) -> np.ndarray:
    out = np.array(edit(kind, names, values.copy()), dtype=float)
    if out.shape != values.shape or not np.all(np.isfinite(out)):
        raise ValueError(f"edit_params({kind!r}, ...) returned {out.shape} values (finite: "
                         f"{bool(np.all(np.isfinite(out)))}); expected {values.shape[0]} finite values")
    return out


def make_scenario(spec: Spec, method: str = "proposed", duration: float | None = None,
                  ablations: tuple[str, ...] = (), seed: int | None = None,
                  baseline_gains: tuple[float, ...] | None = None, quantised: bool = True, *,
                  edit_params: ParamEdit | None = None) -> Scenario:
    """The scenario of one run; ``edit_params`` replaces the parameter vectors (module docstring)."""
    if method not in METHODS:
        raise UserError(f"method = {method!r}: expected one of {', '.join(METHODS)}")
    try:
        st = Structure.from_spec(spec, ablations=tuple(ablations))
    except ValueError as exc:
        raise UserError(f"ablations = {list(ablations)!r}: {exc}; expected any of {', '.join(ABLATIONS)}") from None
    if method != "proposed" and ablations:
        raise UserError("ablations apply to the proposed method only (docs/baseline.md B2, B3)")
    ps = PlantStructure.from_spec(spec, quantised=quantised)
    T, h, n_sub, K = timing(spec, duration)
    n = spec.n
    if method == "proposed":
        cparams = np.array(param_values(spec, tuple(ablations)))
    else:
        names_ = baseline.GAINS[method]
        if baseline_gains is None or len(baseline_gains) != len(names_) * n:
            raise UserError(f"baseline_gains = {baseline_gains!r}: expected {len(names_) * n} values, "
                            f"{', '.join(names_)} per joint (docs/baseline.md)")
        cparams = np.array(baseline.baseline_param_values(spec, list(baseline_gains), method=method))
    pparams = np.array(plant_param_values(spec))
    library = tuple(float(v) for v in cparams)
    if edit_params is not None:
        names = tuple(g.name for g in controller_functions(st, method)[1].port("params").signals)
        cparams = _edited(edit_params, "controller", names, cparams)
        pparams = _edited(edit_params, "plant", tuple(plant_param_layout(n).names()), pparams)
    seed_, pulses, table, index, noise = _draws(spec, K, T, seed)
    q0 = np.array([spec.reference.offset[i] for i in range(n)])  # q(0) = q_d(0) (Section IV, docs/plant.md §8)
    x0 = np.zeros(len(ps.state_names()))
    names = ps.state_names()
    for i in range(n):
        x0[names.index(f"j{i + 1}_q")] = q0[i]
    G = _gravity(ps)(x0, pparams)[0]
    if ps.level == "P1":
        for i in range(n):
            x0[names.index(f"j{i + 1}_tau_J")] = G[i]
    gear = np.array(spec.model.gear)
    return Scenario(spec=spec, method=method, ablations=tuple(ablations), st=st, ps=ps, T=T, h=h, n_sub=n_sub, K=K,
                    seed=seed_, ctrl_params=cparams, plant_params=pparams,
                    ref_params=np.array(reference_param_values(spec)), pulses=tuple(pulses), pulse_table=table,
                    pulse_index=index, noise=noise, x0=x0, tau_J0=G, u_hold0=G / gear,
                    baseline_gains=None if baseline_gains is None else tuple(float(k) for k in baseline_gains),
                    library_params=library)
