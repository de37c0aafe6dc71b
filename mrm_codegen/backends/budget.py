"""Rounding-error bounds that hold over whole input boxes, and the error budget over the input contract.

What is bounded (the manifest's ``error_budget``): for every input ``x`` of a box and the spec's
parameters ``p``,

    | generated code in precision u, fed fl(x) and fl(p)  −  the exact math at (x, p) |

where ``fl`` rounds to the library's precision (round to nearest). The float library is fed the
float roundings of the exact measurements (a caller converting double measurements, or a sensor
value that is not a float number); a double library takes its double inputs and the spec's double
parameters exactly. The conversion of a raw sensor reading (an encoder count times a scale) is the
caller's computation and is not included.

:func:`~mrm_codegen.backends.interval.evaluate` gives every IR node ``(lo, hi, err)``: an enclosure of its
exact value over a box and a bound on |computed − exact| at every point of it
(:mod:`mrm_codegen.backends.interval`, one rule per IR operator).

It is a bound under these assumptions: IEEE-754 arithmetic with round to nearest (no flush to zero),
the libm's float/double exp, tan, atan, tanh within ``LIB_U``/2 ulp, and a printed expression that
rounds no more often than the IR node it comes from (products and quotients are grouped, sums and
products may be reassociated by the CSE; each is counted with as many roundings as the IR has, or more).
Every endpoint computed in double is widened outward and every error rounded up.

:func:`bound_over_box` maximises it by branch and bound: sub-boxes are split along their relatively
widest side, largest bound first; the result is the maximum over the final partition, an upper bound
over the whole box however early the search stops (stopping early only makes it looser).
"""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from decimal import ROUND_CEILING, Decimal

import numpy as np
import sympy as sp

from mrm_codegen.backends import contract
from mrm_codegen.backends.accuracy import U_SINGLE, physical_inputs
from mrm_codegen.backends.interval import ETA, Node, evaluate, mag
from mrm_codegen.spec.schema import Spec
from mrm_codegen.symbolic.ir import Function
from mrm_codegen.symbolic.parameters import joint_param_values

# ---------------------------------------------------------------------------------------------
# the declared inputs


@dataclass(frozen=True)
class Declared:
    """An input element's declared values: the interval ``[lo, hi]`` (``lo == hi`` for a parameter)."""

    lo: float
    hi: float
    source: str  # "contract" (a meas/ref range of contract.INPUTS) or "params" (the spec's value)


_JOINT_FIELD = re.compile(r"^j(\d+)_(.+)$")


def declared_inputs(fn: Function, spec: Spec, params: Sequence[float], joint: int = 0) -> dict[sp.Symbol, Declared]:
    """Every input element of ``fn`` the contract declares: meas/ref elements with their physical range
    (:data:`contract.INPUTS`), parameters at the spec's values. A component law's joint-free signals
    are joint ``joint``'s. Other inputs (the state, a component's internal signals) are absent: the
    contract admits any finite state."""
    ranges = {(r.port, r.field): r for r in contract.INPUTS}
    joints = [joint_param_values(spec, i) for i in range(spec.n)]
    out: dict[sp.Symbol, Declared] = {}
    for port in fn.inputs:
        for k, (sig, sym) in enumerate(zip(port.signals, port.values, strict=True)):
            m = _JOINT_FIELD.match(sig.name)
            i, field = (int(m.group(1)) - 1, m.group(2)) if m else (joint, sig.name)
            if port.name == "params":
                v = float(params[k])
                out[sym] = Declared(v, v, "params")
            elif port.name == "jparams":
                v = spec.controller.sample_period if field == "T" else float(joints[i][field])
                out[sym] = Declared(v, v, "params")
            elif (port.name, field) in ranges:
                b = ranges[(port.name, field)].bound(joints[i])
                out[sym] = Declared(-b, b, "contract")
    return out


def input_error(lo: np.ndarray, hi: np.ndarray, is_param: bool, u: float) -> np.ndarray:
    """Error of an input as the library receives it: none in double (the spec's and the caller's
    doubles are the exact values); in single the rounding to float (a parameter's exactly)."""
    if u != U_SINGLE:
        return np.zeros(np.broadcast(lo, hi).shape)
    if is_param:
        v = np.asarray(lo, dtype=np.float64)
        return np.abs(v.astype(np.float32).astype(np.float64) - v)  # exact: Sterbenz
    return u * mag(np.asarray(lo), np.asarray(hi)) + ETA[u] / 2


def _env(decl: Mapping[sp.Symbol, Declared], dims: Sequence[sp.Symbol], lo: np.ndarray, hi: np.ndarray,
         u: float) -> dict[sp.Symbol, Node]:
    env: dict[sp.Symbol, Node] = {}
    for s, d in decl.items():
        if s in dims:
            k = dims.index(s)
            env[s] = (lo[:, k], hi[:, k], input_error(lo[:, k], hi[:, k], False, u))
        elif d.source == "params":
            v = np.asarray(d.lo)
            env[s] = (v, v, input_error(v, v, True, u))
    return env


def dependencies(fn: Function, expr: sp.Expr) -> set[sp.Symbol]:
    """The input symbols ``expr`` of ``fn`` depends on (through the body)."""
    defs = {a.target: a.expr for a in fn.body}
    inputs = set(fn.input_symbols())
    seen: set[sp.Symbol] = set()
    out: set[sp.Symbol] = set()
    stack = list(sp.sympify(expr).free_symbols)
    while stack:
        s = stack.pop()
        if s in seen:
            continue
        seen.add(s)
        if s in inputs:
            out.add(s)
        else:
            stack.extend(defs[s].free_symbols)
    return out


@dataclass(frozen=True)
class BoxBound:
    bound: float  # upper bound of the error over the whole box
    best_point: dict[sp.Symbol, float]  # the sub-box centre with the largest bound at a point
    best_at_point: float  # the bound there: the true supremum lies in [best_at_point, bound]
    boxes: int  # sub-boxes evaluated
    stop: str  # "tight" (bound within rtol of best_at_point), "stalled" or "budget"


def bound_over_box(fn: Function, expr: sp.Expr, decl: Mapping[sp.Symbol, Declared], u: float,
                   rtol: float = 0.05, stall: float = 0.01, min_boxes: int = 2000, max_boxes: int = 200_000,
                   batch: int = 512) -> BoxBound:
    """Best-first branch and bound of the error bound of ``expr`` over the declared box of its inputs.

    Each round halves the ``batch`` sub-boxes with the largest bound along their relatively widest
    side. It stops when the largest bound is within ``rtol`` of the largest bound at a sub-box centre
    ("tight"), when it fell by less than ``stall`` (relative) while the number of sub-boxes doubled
    (checked from ``min_boxes`` on, "stalled": a thin region of large error, e.g. the edge of the tan
    clamp of the torque estimate between the two encoder angles, which sub-box centres rarely hit), or
    after ``max_boxes``. In every case the result is the maximum over a partition of the box: an upper
    bound over all of it.
    """
    dims = sorted((s for s in dependencies(fn, expr) if decl[s].source == "contract"), key=str)
    lo0 = np.array([[decl[s].lo for s in dims]], dtype=np.float64).reshape(1, len(dims))
    hi0 = np.array([[decl[s].hi for s in dims]], dtype=np.float64).reshape(1, len(dims))
    width0 = np.where(hi0 - lo0 > 0, hi0 - lo0, 1.0)

    def upper(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        (_, _, err), = evaluate(fn, _env(decl, dims, lo, hi, u), [expr], u)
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


def point_bounds(fn: Function, inputs: Sequence[np.ndarray], u: float, params_ports: Sequence[str] = (
        "params", "jparams")) -> list[np.ndarray]:
    """The bound at each of a batch of points (arrays (batch, size) per input port), per output port
    (arrays (batch, size)); parameters get their exact float rounding error, every other input u·|x|."""
    batch = np.asarray(inputs[0]).reshape(-1, fn.inputs[0].size).shape[0]
    env: dict[sp.Symbol, Node] = {}
    for port, arr in zip(fn.inputs, inputs, strict=True):
        a = np.asarray(arr, dtype=np.float64).reshape(batch, port.size)
        for k, sym in enumerate(port.values):
            env[sym] = (a[:, k], a[:, k], input_error(a[:, k], a[:, k], port.name in params_ports, u))
    out = []
    for p in fn.outputs:
        nodes = evaluate(fn, env, list(p.values), u)
        out.append(np.stack([np.broadcast_to(err, (batch,)) for _, _, err in nodes], axis=-1))
    return out


def round_up(x: float, digits: int = 2) -> float:
    """The smallest number of ``digits`` significant digits >= x (a bound must not be rounded down)."""
    if x == 0 or not math.isfinite(x):
        return float(x)
    d = Decimal(x)  # exact, and so are scaleb and to_integral_value
    shift = d.adjusted() - (digits - 1)
    return float(d.scaleb(-shift).to_integral_value(ROUND_CEILING).scaleb(shift))  # nearest: still >= x


def sample_inputs(fn: Function, spec: Spec, draws: np.ndarray, params: Sequence[float]) -> list[np.ndarray]:
    """:func:`accuracy.physical_inputs` at the spec's parameters (their draws set to 1/2, which maps to
    the spec's value exactly), so that the samples see the library the contract describes."""
    d = np.array(draws, dtype=np.float64)
    k = 0
    for port in fn.inputs:
        if port.name in ("params", "jparams"):
            d[:, k:k + port.size] = 0.5
        k += port.size
    return physical_inputs(fn, spec, d, params=params)
