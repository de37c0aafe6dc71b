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
the libm's float/double exp, tan, atan, tanh within ``LIB_U``/2 ulp (exp: the generated kernel's proven bound
with ``math = "kernels"``), and a printed expression that
rounds no more often than the IR node it comes from (products and quotients are grouped, sums and
products may be reassociated by the CSE; each is counted with as many roundings as the IR has, or more).
Every endpoint computed in double is widened outward and every error rounded up.

Its maximum over a box of inputs is :func:`mrm_codegen.backends.box_bound.bound_over_box`; the box is
given as numbers, never as a spec.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from decimal import ROUND_CEILING, Decimal

import numpy as np
import sympy as sp

from mrm_codegen.backends.accuracy import U_SINGLE
from mrm_codegen.backends.interval import ETA, Node, evaluate, mag
from mrm_codegen.symbolic.ir import Function


def input_error(lo: np.ndarray, hi: np.ndarray, is_param: bool, u: float) -> np.ndarray:
    """Error of an input as the library receives it: none in double (the spec's and the caller's
    doubles are the exact values); in single the rounding to float (a parameter's exactly)."""
    if u != U_SINGLE:
        return np.zeros(np.broadcast(lo, hi).shape)
    if is_param:
        v = np.asarray(lo, dtype=np.float64)
        return np.abs(v.astype(np.float32).astype(np.float64) - v)  # exact: Sterbenz
    return u * mag(np.asarray(lo), np.asarray(hi)) + ETA[u] / 2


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


def point_bounds(fn: Function, inputs: Sequence[np.ndarray], u: float, params_ports: Sequence[str] = (
        "params", "jparams"), math: str = "libm") -> list[np.ndarray]:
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
        nodes = evaluate(fn, env, list(p.values), u, math)
        out.append(np.stack([np.broadcast_to(err, (batch,)) for _, _, err in nodes], axis=-1))
    return out


def round_up(x: float, digits: int = 2) -> float:
    """The smallest number of ``digits`` significant digits >= x (a bound must not be rounded down)."""
    if x == 0 or not math.isfinite(x):
        return float(x)
    d = Decimal(x)  # exact, and so are scaleb and to_integral_value
    shift = d.adjusted() - (digits - 1)
    return float(d.scaleb(-shift).to_integral_value(ROUND_CEILING).scaleb(shift))  # nearest: still >= x
