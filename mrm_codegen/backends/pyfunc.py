"""Straight-line Python from an IR :class:`~mrm_codegen.symbolic.ir.Function` (one statement per
assignment, printed by SymPy's NumPy printer): the plant's gravity for the scenario and verify's
quantisation condition, and the tests' independent printer of the IR. The Python closed loop evaluates its
plant with CasADi instead (:func:`mrm_codegen.backends.casadi.batched`: NumPy's per-call cost on few-element
arrays made this function 15× slower per RK4 step). The callable takes one array per input port, shape
(size,) or (batch, size), and returns one array per output port of the same leading shape.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable

import numpy as np
import sympy as sp
from sympy.printing.numpy import NumPyPrinter

from mrm_codegen.symbolic.interpret import walk
from mrm_codegen.symbolic.ir import Assignment, Function, Port

PyFunc = Callable[..., list[np.ndarray]]


def _ident(sym: sp.Symbol) -> str:
    return "v_" + sym.name


def python_source(fn: Function) -> str:
    """The function's Python text: the walk of :func:`~mrm_codegen.symbolic.interpret.walk`, each
    expression printed by SymPy's NumPy printer (checked against the IR operator set by
    tests/symbolic/test_ir_closed.py)."""
    printer = NumPyPrinter({"fully_qualified_modules": True, "allow_unknown_functions": False})
    names = {s: sp.Symbol(_ident(s)) for s in fn.input_symbols()}
    names.update({a.target: sp.Symbol(_ident(a.target)) for a in fn.body})
    args = ", ".join(f"in_{p.name}" for p in fn.inputs)
    lines = [f"def {fn.name}({args}):"]
    outs: list[str] = []

    def load(p: int, k: int, sym: sp.Symbol) -> None:
        lines.append(f"    {_ident(sym)} = in_{fn.inputs[p].name}[..., {k}]")

    def assign(a: Assignment) -> None:
        lines.append(f"    {_ident(a.target)} = {printer.doprint(a.expr.xreplace(names))}  # {a.equation}")

    def output(p: Port) -> None:
        vals = ", ".join(printer.doprint(sp.sympify(v).xreplace(names)) for v in p.values)
        outs.append(f"_stack([{vals}])")

    walk(fn, load, assign, output)
    lines.append(f"    return [{', '.join(outs)}]")
    return "\n".join(lines) + "\n"


def _stack(values: list) -> np.ndarray:
    arrs = [np.asarray(v, dtype=float) for v in values]
    shape = np.broadcast_shapes(*(a.shape for a in arrs))
    return np.stack([np.broadcast_to(a, shape) for a in arrs], axis=-1)


def compile_python(fn: Function) -> PyFunc:
    src = python_source(fn)
    env: dict = {"numpy": np, "functools": functools, "math": math, "_stack": _stack}
    exec(compile(src, f"<ir:{fn.name}>", "exec"), env)  # noqa: S102 - source printed from our own IR
    f = env[fn.name]

    def call(*inputs: np.ndarray) -> list[np.ndarray]:
        with np.errstate(all="ignore"):
            return f(*(np.asarray(a, dtype=float) for a in inputs))

    return call
