"""Direct evaluation of an IR :class:`~mrm_codegen.symbolic.ir.Function` from its SymPy expressions.

This is the "symbolic source" evaluation the generated code is compared with: each assignment is
lambdified on its own and evaluated in order (NumPy, float64; inputs may carry a leading batch
dimension). It is slow and meant for tests and the reference simulation, not for deployment.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cached_property

import numpy as np
import sympy as sp

from mrm_codegen.symbolic.ir import Function


class Evaluator:
    def __init__(self, fn: Function) -> None:
        self.fn = fn

    @cached_property
    def _compiled(self):
        ins = self.fn.input_symbols()
        env = list(ins)
        steps = []
        for a in self.fn.body:
            steps.append(sp.lambdify(env, a.expr, "numpy"))
            env = [*env, a.target]
        outs = [sp.lambdify(env, list(p.values), "numpy") for p in self.fn.outputs]
        return steps, outs

    def __call__(self, *inputs: Sequence[float] | np.ndarray) -> list[np.ndarray]:
        """Evaluate with one array per input port (shape (size,) or (batch, size))."""
        steps, outs = self._compiled
        cols: list[np.ndarray] = []
        for port, arr in zip(self.fn.inputs, inputs, strict=True):
            a = np.asarray(arr, dtype=float)
            if a.shape[-1] != port.size:
                raise ValueError(f"{self.fn.name}: input {port.name} has size {a.shape[-1]}, expected {port.size}")
            cols += [a[..., k] for k in range(port.size)]
        with np.errstate(all="ignore"):
            for f in steps:
                cols.append(np.asarray(f(*cols), dtype=float))
            shape = cols[0].shape
            return [np.stack([np.broadcast_to(np.asarray(v, dtype=float), shape) for v in f(*cols)], axis=-1)
                    for f in outs]
