"""The error bound of :mod:`mrm_codegen.backends.budget` maximised over a declared box of inputs.

:func:`bound_over_box` maximises it by branch and bound: sub-boxes are split along their relatively
widest side, largest bound first; the result is the maximum over the final partition, an upper bound
over the whole box however early the search stops (stopping early only makes it looser).

The box is given as numbers (:class:`Declared` per input symbol); a back end never sees the spec:
:func:`mrm_codegen.pipeline.inputs.declared_inputs` makes the box of the input contract from it.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import sympy as sp

from mrm_codegen.backends.budget import dependencies, input_error
from mrm_codegen.backends.interval import Node, evaluate
from mrm_codegen.symbolic.ir import Function


@dataclass(frozen=True)
class Declared:
    """An input element's declared values: the interval ``[lo, hi]`` (``lo == hi`` for a parameter)."""

    lo: float
    hi: float
    source: str  # "contract" (a meas/ref range of contract.INPUTS) or "params" (the spec's value)


def _fixed_env(decl: Mapping[sp.Symbol, Declared], dims: Sequence[sp.Symbol], deps: set[sp.Symbol],
               u: float) -> dict[sp.Symbol, Node]:
    """The parameters' part of the environment: the same for every sub-box, so it is made once per bound, and
    only of the parameters ``expr`` depends on (``deps``): a 7-joint controller declares hundreds of parameters,
    and remaking all of them per round dominated ``generate``."""
    env: dict[sp.Symbol, Node] = {}
    in_dims = set(dims)
    for s, d in decl.items():
        if s in deps and s not in in_dims and d.source == "params":
            v = np.asarray(d.lo)
            env[s] = (v, v, input_error(v, v, True, u))
    return env


def _env(fixed: Mapping[sp.Symbol, Node], dims: Sequence[sp.Symbol], lo: np.ndarray, hi: np.ndarray,
         u: float) -> dict[sp.Symbol, Node]:
    env: dict[sp.Symbol, Node] = dict(fixed)
    for k, s in enumerate(dims):
        env[s] = (lo[:, k], hi[:, k], input_error(lo[:, k], hi[:, k], False, u))
    return env


@dataclass(frozen=True)
class BoxBound:
    bound: float  # upper bound of the error over the whole box
    best_point: dict[sp.Symbol, float]  # the sub-box centre with the largest bound at a point
    best_at_point: float  # the bound there: the true supremum lies in [best_at_point, bound]
    boxes: int  # sub-boxes evaluated
    stop: str  # "tight" (bound within rtol of best_at_point), "stalled" or "budget"


def bound_over_box(fn: Function, expr: sp.Expr, decl: Mapping[sp.Symbol, Declared], u: float,
                   rtol: float = 0.05, stall: float = 0.01, min_boxes: int = 2000, max_boxes: int = 200_000,
                   batch: int = 512, math_mode: str = "libm") -> BoxBound:
    """Best-first branch and bound of the error bound of ``expr`` over the declared box of its inputs.

    Each round halves the ``batch`` sub-boxes with the largest bound along their relatively widest
    side. It stops when the largest bound is within ``rtol`` of the largest bound at a sub-box centre
    ("tight"), when it fell by less than ``stall`` (relative) while the number of sub-boxes doubled
    (checked from ``min_boxes`` on, "stalled": a thin region of large error, e.g. the edge of the tan
    clamp of the torque estimate between the two encoder angles, which sub-box centres rarely hit), or
    after ``max_boxes``. In every case the result is the maximum over a partition of the box: an upper
    bound over all of it. ``math_mode``: the library calls' allowance (``accuracy.library_u``).
    """
    deps = dependencies(fn, expr)
    dims = sorted((s for s in deps if decl[s].source == "contract"), key=str)
    lo0 = np.array([[decl[s].lo for s in dims]], dtype=np.float64).reshape(1, len(dims))
    hi0 = np.array([[decl[s].hi for s in dims]], dtype=np.float64).reshape(1, len(dims))
    width0 = np.where(hi0 - lo0 > 0, hi0 - lo0, 1.0)
    fixed = _fixed_env(decl, dims, deps, u)

    def upper(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        (_, _, err), = evaluate(fn, _env(fixed, dims, lo, hi, u), [expr], u, math_mode)
        return np.broadcast_to(err, (lo.shape[0],)).astype(np.float64)

    pool_lo, pool_hi, pool_u = lo0, hi0, upper(lo0, hi0)
    # lower bounds: the bound at the centre and (few dimensions) at the corners of the box
    cands = [(lo0[0] + hi0[0]) / 2]
    if len(dims) <= 8:
        cands += [np.where(np.array(bits, dtype=bool), hi0[0], lo0[0]) for bits in itertools.product(
            (0, 1), repeat=len(dims))]
    pts = np.array(cands).reshape(len(cands), len(dims))
    at = upper(pts, pts)
    best_pt, best_l = pts[int(np.argmax(at))], float(np.max(at))
    n, checkpoint, stop = 1 + len(cands), (min_boxes, math.inf), "tight"
    while dims:
        top = float(np.max(pool_u))
        if top <= (1 + rtol) * best_l:
            stop = "tight"
            break
        if n >= max_boxes:
            stop = "budget"
            break
        if n >= checkpoint[0]:
            if top >= (1 - stall) * checkpoint[1]:
                stop = "stalled"
                break
            checkpoint = (2 * n, top)
        order = np.argsort(-pool_u, kind="stable")
        take = order[:batch]
        take = take[pool_u[take] > (1 + rtol) * best_l]
        keep = np.setdiff1d(np.arange(len(pool_u)), take)
        lo, hi = pool_lo[take], pool_hi[take]
        rows = np.arange(len(take))
        d = np.argmax((hi - lo) / width0, axis=1)
        mid = (lo[rows, d] + hi[rows, d]) / 2
        left_hi, right_lo = hi.copy(), lo.copy()
        left_hi[rows, d] = mid
        right_lo[rows, d] = mid
        new_lo, new_hi = np.concatenate([lo, right_lo]), np.concatenate([left_hi, hi])
        new_u = upper(new_lo, new_hi)
        c = (new_lo + new_hi) / 2
        cu = upper(c, c)
        k = int(np.argmax(cu))
        if cu[k] > best_l:
            best_l, best_pt = float(cu[k]), c[k]
        n += 2 * len(new_u)
        pool_lo = np.concatenate([pool_lo[keep], new_lo])
        pool_hi = np.concatenate([pool_hi[keep], new_hi])
        pool_u = np.concatenate([pool_u[keep], new_u])
    return BoxBound(float(np.max(pool_u)), {s: float(v) for s, v in zip(dims, best_pt, strict=True)}, best_l,
                    n, stop)
