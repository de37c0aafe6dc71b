"""Direct evaluation of an IR :class:`~mrm_codegen.symbolic.ir.Function` from its SymPy expressions.

This is the "symbolic source" evaluation the generated code is compared with: the IR's operators in
NumPy float64, one rule each (:class:`~mrm_codegen.symbolic.interpret.Compiler`: the function is walked
once into a straight-line program over its distinct sub-expressions; inputs may carry a leading batch
dimension). Like the printers it folds a product's numeric factors into one literal. It is slow and
meant for tests and the reference simulation, not for deployment.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cached_property

import numpy as np
import sympy as sp

from mrm_codegen.symbolic.interpret import Compiler
from mrm_codegen.symbolic.ir import Function


def _fold(f, *xs: np.ndarray) -> np.ndarray:
    out = xs[0]
    for x in xs[1:]:
        out = f(out, x)
    return out


def _sum(*xs: np.ndarray) -> np.ndarray:
    return _fold(np.add, *xs)


def _prod(*xs: np.ndarray) -> np.ndarray:
    return _fold(np.multiply, *xs)


class _NumpyRules(Compiler):
    NAME = "Evaluator"

    def op_Number(self, e: sp.Expr) -> int:
        return self.constant(float(e))

    def op_Add(self, e: sp.Add) -> int:
        ks = [self(a) for a in e.args]
        return self.emit(np.add if len(ks) == 2 else _sum, *ks)

    def op_Mul(self, e: sp.Mul) -> int:
        numeric = [a for a in e.args if a.is_number]
        ks = [self(a) for a in e.args if not a.is_number]
        if numeric:
            ks.insert(0, self.constant(float(sp.Mul(*numeric))))
        if len(ks) == 1:
            return ks[0]
        return self.emit(np.multiply if len(ks) == 2 else _prod, *ks)

    def op_Pow(self, e: sp.Pow) -> int:
        b = self(e.base)
        if e.exp == sp.S.Half:
            return self.emit(np.sqrt, b)
        n = int(e.exp)  # the operator set: a non-zero integer otherwise
        return self.emit(lambda x: x**n, b)  # as NumPy's ``**``: x*x for n = 2

    def _call(self, f, e: sp.Expr) -> int:
        return self.emit(f, *[self(a) for a in e.args])

    def op_exp(self, e: sp.Expr) -> int:
        return self._call(np.exp, e)

    def op_log(self, e: sp.Expr) -> int:
        return self._call(np.log, e)

    def op_sin(self, e: sp.Expr) -> int:
        return self._call(np.sin, e)

    def op_cos(self, e: sp.Expr) -> int:
        return self._call(np.cos, e)

    def op_tan(self, e: sp.Expr) -> int:
        return self._call(np.tan, e)

    def op_atan(self, e: sp.Expr) -> int:
        return self._call(np.arctan, e)

    def op_tanh(self, e: sp.Expr) -> int:
        return self._call(np.tanh, e)

    def op_Abs(self, e: sp.Expr) -> int:
        return self._call(np.abs, e)

    def op_sign(self, e: sp.Expr) -> int:
        return self._call(np.sign, e)

    def op_floor(self, e: sp.Expr) -> int:
        return self._call(np.floor, e)

    def op_Min(self, e: sp.Expr) -> int:
        return self.emit(lambda *xs: _fold(np.minimum, *xs), *[self(a) for a in e.args])

    def op_Max(self, e: sp.Expr) -> int:
        return self.emit(lambda *xs: _fold(np.maximum, *xs), *[self(a) for a in e.args])


class Evaluator:
    def __init__(self, fn: Function) -> None:
        self.fn = fn

    @cached_property
    def _compiled(self):
        rules = _NumpyRules(self.fn.input_symbols())
        outs = rules.run(self.fn, [[rules.env[s] for s in p.values] for p in self.fn.inputs])  # their slots
        sizes = [len(o) for o in outs]
        return rules.program([k for o in outs for k in o]), sizes

    def __call__(self, *inputs: Sequence[float] | np.ndarray) -> list[np.ndarray]:
        """Evaluate with one array per input port (shape (size,) or (batch, size))."""
        program, sizes = self._compiled
        cols: list[np.ndarray] = []
        for port, arr in zip(self.fn.inputs, inputs, strict=True):
            a = np.asarray(arr, dtype=float)
            if a.shape[-1] != port.size:
                raise ValueError(f"{self.fn.name}: input {port.name} has size {a.shape[-1]}, expected {port.size}")
            cols += [a[..., k] for k in range(port.size)]
        with np.errstate(all="ignore"):
            values = program(*cols)
        shape = cols[0].shape
        out, k = [], 0
        for n in sizes:
            out.append(np.stack([np.broadcast_to(np.asarray(v, dtype=float), shape) for v in values[k:k + n]],
                                axis=-1))
            k += n
        return out
