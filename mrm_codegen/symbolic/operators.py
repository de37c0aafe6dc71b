"""The IR's closed operator set: the SymPy node kinds a :class:`~mrm_codegen.symbolic.ir.Function` may hold.

Every consumer of the IR (the C and NumPy printers, the Python twin, the evaluators, the error
bounds, ball arithmetic, CasADi) supplies one rule per kind listed here, so a kind outside the list
would be mistranslated or refused by some of them. :func:`check_function` refuses it where the
Function is built instead, naming the function, the assignment or output and the operator.

The list is what the tool builds, found by walking every Function (controller init/step, the
component laws, the baseline, the plant's rk4/outputs/energy/gravity/sensors at both levels, the
reference, under every interpretation switch): sums, products, powers with a non-zero integer exponent
or 1/2, exp, log (only the P1 spring energy), sin, cos, tan, atan, tanh, |x|, sgn, floor (the quantised
encoders), Min and Max; numbers are integers, rationals, floats and π.
"""

from __future__ import annotations

from collections.abc import Iterable

import sympy as sp

#: operator kind → SymPy class. "Symbol" and "Number" are the leaves (input or intermediate symbols;
#: the literals of :data:`NUMBERS`)
OPERATORS: dict[str, type] = {
    "Symbol": sp.Symbol, "Number": sp.Number,
    "Add": sp.Add, "Mul": sp.Mul, "Pow": sp.Pow,
    "exp": sp.exp, "log": sp.log, "sin": sp.sin, "cos": sp.cos, "tan": sp.tan, "atan": sp.atan, "tanh": sp.tanh,
    "Abs": sp.Abs, "sign": sp.sign, "floor": sp.floor, "Min": sp.Min, "Max": sp.Max,
}
#: the number classes a "Number" leaf may be (±∞ and NaN are not: no consumer has a value for them)
NUMBERS: tuple[type, ...] = (sp.Integer, sp.Rational, sp.Float, type(sp.pi))
#: the elementary (one-argument, library-call) functions among the operators
ELEMENTARY: tuple[str, ...] = ("exp", "log", "sin", "cos", "tan", "atan", "tanh")

_KIND: dict[type, str | None] = {}


def kind_of(e: sp.Basic) -> str | None:
    """The operator kind of the node ``e`` (a key of :data:`OPERATORS`), None if it is not one."""
    cls = type(e)
    if cls not in _KIND:
        if issubclass(cls, NUMBERS):
            _KIND[cls] = "Number"
        else:
            # the most derived declared class (Integer is a Number, Dummy a Symbol); Number leaves
            # other than NUMBERS (oo, nan) and other NumberSymbols (E) are not declared
            _KIND[cls] = next((k for c in cls.__mro__ for k, t in OPERATORS.items()
                               if t is c and k != "Number"), None)
    return _KIND[cls]


def _pow_exponent_ok(e: sp.Pow) -> bool:
    x = e.exp
    return (x.is_Integer and x != 0) or x == sp.S.Half


def undeclared(expr: sp.Basic, seen: set[sp.Basic] | None = None) -> str | None:
    """The first node of ``expr`` that is not in the operator set, described; None if all are.

    ``seen`` holds nodes already checked (shared sub-expressions are checked once)."""
    seen = set() if seen is None else seen
    stack = [expr]
    while stack:
        e = stack.pop()
        if e in seen:
            continue
        seen.add(e)
        kind = kind_of(e)
        if kind is None:
            return f"{type(e).__name__} ({e})"
        if kind == "Pow" and not _pow_exponent_ok(e):  # type: ignore[arg-type]
            return f"Pow with exponent {e.exp} ({e}; the IR admits non-zero integers and 1/2)"  # type: ignore[attr-defined]
        stack.extend(e.args)
    return None


def check_expressions(function: str, items: Iterable[tuple[str, sp.Basic]]) -> None:
    """Raise ValueError naming ``function``, the item and the operator if an expression of ``items``
    ((where, expression) pairs) uses a node outside the operator set."""
    seen: set[sp.Basic] = set()
    for where, expr in items:
        bad = undeclared(sp.sympify(expr), seen)
        if bad is not None:
            raise ValueError(f"{function}: {where} uses {bad}, which is not an IR operator "
                             f"(expected one of {', '.join(OPERATORS)}; symbolic/operators.py)")
