"""Parameter-only denominators of an IR function, for the run-time parameter check.

The generated step divides by expressions of parameters only (e.g. 1/B_i with B_i = 1/(I_im γ_i)).
Each parameter being finite and > 0 does not make such a product safe: I_im = γ_i = 1e200 underflows
B_i to 0. :func:`parameter_denominators` returns a function that evaluates every such denominator
from the parameters alone, with the parameter-only intermediates inlined down to the raw parameters,
so it divides only by raw parameters (which the check has already required to be > 0); the check
then requires every denominator to be a normal number, which keeps each reciprocal finite.
"""

from __future__ import annotations

import sympy as sp

from mrm_codegen.symbolic.ir import Function, Port, Signal


def parameter_denominators(fn: Function, port: int) -> Function:
    """Outputs: the distinct parameter-only denominators of ``fn``, in order of first use."""
    params = fn.inputs[port]
    raw = {v for v in params.values if isinstance(v, sp.Symbol)}
    inlined: dict[sp.Symbol, sp.Expr] = {}
    for a in fn.body:
        if a.expr.free_symbols and a.expr.free_symbols <= (raw | set(inlined)):
            inlined[a.target] = a.expr.xreplace(inlined)
    found: list[tuple[str, sp.Expr]] = []
    seen: set[sp.Expr] = set()
    exprs = [(a.target.name, a.expr) for a in fn.body]
    exprs += [(f"{p.name}[{k}]", sp.sympify(v)) for p in fn.outputs for k, v in enumerate(p.values)]
    for where, e in exprs:
        for node in sp.preorder_traversal(e):
            if not (isinstance(node, sp.Pow) and node.exp.is_negative):
                continue
            base = node.base
            if base.is_Number or not base.free_symbols or not base.free_symbols <= (raw | set(inlined)):
                continue
            if base.free_symbols <= raw and isinstance(base, sp.Symbol):
                continue  # a raw parameter: already required to be > 0 and finite
            value = base.xreplace(inlined)
            if value not in seen:
                seen.add(value)
                found.append((where, value))
    signals = tuple(Signal(f"d{k}", "SI", f"parameter-only denominator in {where}")
                    for k, (where, _) in enumerate(found))
    out = Port("denominators", "parameter-only denominators (must be normal numbers)", signals,
               tuple(v for _, v in found))
    return Function(f"{fn.name}_param_denominators", "parameter-only denominators of " + fn.name, fn.equations,
                    (params,), (out,), ())
