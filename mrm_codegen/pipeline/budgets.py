"""The manifest's error budgets: per function, output port and signal, a rounding-error bound of each precision
over the input contract (or an estimate at samples) and the float32 error measured on the generated NumPy
module (docs/accuracy.md).

``generate`` writes them into ``manifest.json``; the tests of the budgets draw the same samples
(:data:`BUDGET_SAMPLES`, :data:`BUDGET_SEED`).
"""

from __future__ import annotations

import types
from collections.abc import Mapping, Sequence

import numpy as np

from mrm_codegen.backends import accuracy, box_bound, budget
from mrm_codegen.backends.schedule import Program
from mrm_codegen.options import MathLib, Precision
from mrm_codegen.pipeline import inputs
from mrm_codegen.spec.schema import Spec
from mrm_codegen.symbolic.ir import Function

#: the NumPy module's function prefix (its functions are ``<prefix><name>``)
NUMPY_PREFIX = "mrm_"

#: samples of the error-budget estimate (fixed seed: the manifest must not change between runs)
BUDGET_SAMPLES = 256
BUDGET_SEED = 20240613


def _sig2(x: float) -> float:
    """Two significant digits: the budgets are estimates, and fewer digits keep them machine-stable."""
    return float(f"{x:.2g}")


def error_budgets(fns: list[Function], programs: Mapping[str, Program], spec: Spec, module: types.ModuleType,
                  single: bool, params: Sequence[float], math: MathLib = MathLib.LIBM
                  ) -> dict[str, list[list[dict]]]:
    """Per function, output port and signal: the rounding-error budget of each precision and the
    float32 error measured by running the generated NumPy code in float32 against float64.

    A signal whose every input the contract declares (:func:`inputs.declared_inputs`: meas/ref ranges,
    the spec's parameters) gets ``double_bound``/``single_bound``, a bound over the whole contract
    (:func:`box_bound.bound_over_box`). Any other signal (it depends on the state, which the contract
    admits with any finite value, or on a component's internal inputs) gets ``double_sampled``/
    ``single_sampled``: the largest bound at ``BUDGET_SAMPLES`` physical inputs (:func:`inputs.sample_inputs`,
    fixed seed) — an estimate, not a bound. Bounds and estimates are rounded up to two digits;
    ``single_measured`` (to nearest) is measured at those samples and at the worst points of the bounds.
    ``math``: the C's exp (libm, or the kernel whose proven bound then enters the bounds).
    """
    pv = list(params)
    rng = np.random.default_rng(BUDGET_SEED)
    precs = [(Precision.DOUBLE, accuracy.U_DOUBLE)] + ([(Precision.SINGLE, accuracy.U_SINGLE)] if single else [])
    out: dict[str, list[list[dict]]] = {}
    for fn in fns:
        draws = rng.random((BUDGET_SAMPLES, inputs.n_draws(fn)))
        ins = inputs.sample_inputs(fn, spec, draws, pv)
        decl = inputs.declared_inputs(fn, spec, pv)
        sampled = {name: budget.point_bounds(fn, ins, u, math=math) for name, u in precs}
        where = {sym: (p, k) for p, port in enumerate(fn.inputs) for k, sym in enumerate(port.values)}
        worst: list[list[np.ndarray]] = []  # inputs at the worst points of the single bounds
        ports = []
        for k, port in enumerate(fn.outputs):
            entries = []
            for j, expr in enumerate(port.values):
                e: dict[str, float] = {}
                if budget.dependencies(fn, expr) <= set(decl):
                    for name, u in precs:
                        r = box_bound.bound_over_box(fn, expr, decl, u, math_mode=math)
                        e[f"{name}_bound"] = budget.round_up(r.bound)
                        if name is Precision.SINGLE and r.best_point:
                            x = [a[:1].copy() for a in ins]
                            for sym, v in r.best_point.items():
                                x[where[sym][0]][0, where[sym][1]] = v
                            worst.append(x)
                else:
                    for name, _ in precs:
                        e[f"{name}_sampled"] = budget.round_up(float(np.max(sampled[name][k][:, j])))
                entries.append(e)
            ports.append(entries)
        if single:
            err = _float32_error(module, fn, ins)
            err_worst = _float32_error(module, fn, [np.concatenate([w[p] for w in worst]) for p in range(len(ins))]
                                       ) if worst else None
            for k, entries in enumerate(ports):
                for j, e in enumerate(entries):
                    # the worst points put contract inputs next to sample 0's state: measured only where
                    # the signal does not depend on the state
                    both = err_worst is not None and "single_bound" in e
                    e["single_measured"] = _sig2(max(err[k][j], err_worst[k][j]) if both else err[k][j])
        out[fn.name] = ports
    return out


def _float32_error(module: types.ModuleType, fn: Function, ins: list[np.ndarray]) -> list[list[float]]:
    """max |generated NumPy in float32 - in float64| per output signal over a batch of inputs."""
    f = getattr(module, NUMPY_PREFIX + fn.name)
    module.np = _Float64Libm()  # type: ignore[attr-defined]
    with np.errstate(all="ignore"):
        r64 = f(*ins)
        r32 = f(*[a.astype(np.float32) for a in ins], dtype=np.float32)
    return [[float(v) for v in np.max(np.abs(x32.astype(np.float64) - x64), axis=0)]
            for x32, x64 in zip(r32, r64, strict=True)]


def budget_summary(entries: list[dict]) -> dict[str, float]:
    """Largest budget of a port's signals per key; a "_bound" only if every signal has one (a maximum
    that includes an estimate is an estimate)."""
    summary: dict[str, float] = {}
    for name in Precision:
        vals = [e.get(f"{name}_bound", e.get(f"{name}_sampled")) for e in entries]
        if None in vals:
            continue
        kind = "bound" if all(f"{name}_bound" in e for e in entries) else "sampled"
        summary[f"{name}_{kind}"] = max(vals)
    if all("single_measured" in e for e in entries):
        summary["single_measured"] = max(e["single_measured"] for e in entries)
    return summary


class _Float64Libm:
    """``np`` for the float32 measurement: elementary functions evaluated in float64 and rounded to the
    argument's precision (machine-independent, unlike NumPy's float32 SIMD loops); all else is NumPy."""

    _WRAPPED = ("exp", "tan", "arctan", "tanh", "sin", "cos", "log")

    def __getattr__(self, name: str):
        f = getattr(np, name)
        if name not in self._WRAPPED:
            return f

        def wrapped(x):
            x = np.asarray(x)
            return f(x.astype(np.float64)).astype(x.dtype)

        return wrapped
