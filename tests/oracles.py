"""Independent evaluation of IR functions in high precision (mpmath), for tests only.

Each assignment of the IR is evaluated with mpmath at ``dps`` decimal digits, so the float64 paths
(SymPy-lambdified NumPy, CasADi, generated C/NumPy) can be compared with a result whose own rounding
error is negligible.
"""

from __future__ import annotations

from collections.abc import Sequence

import mpmath as mp
import sympy as sp

from mrm_codegen.symbolic.ir import Function


def mp_evaluate(fn: Function, inputs: Sequence[Sequence[float]], dps: int = 50) -> list[list[mp.mpf]]:
    with mp.workdps(dps):
        env_syms = fn.input_symbols()
        env_vals = [mp.mpf(float(v)) for port in inputs for v in port]
        for a in fn.body:
            f = sp.lambdify(env_syms, a.expr, "mpmath")
            env_vals.append(f(*env_vals))
            env_syms = [*env_syms, a.target]
        outs = []
        for port in fn.outputs:
            f = sp.lambdify(env_syms, list(port.values), "mpmath")
            outs.append([mp.mpf(v) for v in f(*env_vals)])
        return outs
