"""Ball arithmetic (python-flint ``arb``) on the two representations of the controller.

* :func:`compile_sympy` turns a SymPy expression into a function of ``arb`` balls (an interval
  extension): every value of the expression at points of the input balls lies in the output ball.
  Rationals and π are enclosed, never rounded to a float.
* :func:`eval_casadi_tape` runs the instruction tape of a CasADi SX function (e.g. a Jacobian built by
  AD from :func:`mrm_codegen.backends.casadi.to_casadi`) in ball arithmetic. CasADi's constants
  are float64 numbers and are taken exactly as such.

A comparison (``<``, Piecewise condition, CasADi ``OP_LT`` …) that the balls do not decide raises
:class:`Undecided`; callers turn it into an ``UNKNOWN`` verdict, never into a pass.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from fractions import Fraction

import casadi as ca
import sympy as sp
from flint import arb, ctx, fmpq

ArbFn = Callable[..., arb]


class Undecided(ArithmeticError):
    """A comparison between balls that overlap: the sign is not certain."""


def to_arb(x: float | int | Fraction | sp.Basic) -> arb:
    """An exact (or, for irrationals, enclosing) ball for a number."""
    if isinstance(x, sp.Basic):
        return _number(x)
    if isinstance(x, float):
        if not math.isfinite(x):
            return arb("nan")
        f = Fraction(x)
        return arb(fmpq(f.numerator, f.denominator))
    if isinstance(x, Fraction):
        return arb(fmpq(x.numerator, x.denominator))
    return arb(x)


def _number(e: sp.Basic) -> arb:
    if e is sp.pi:
        return arb.pi()
    if e is sp.E:
        return arb.const_e()
    if e.is_Integer:
        return arb(int(e))
    if e.is_Rational:
        return arb(fmpq(int(e.p), int(e.q)))
    if e.is_Float:
        r = sp.Rational(e)  # the exact binary value of the Float
        return arb(fmpq(int(r.p), int(r.q)))
    raise TypeError(f"ball: unsupported number {e!r}")


def sign_of(x: arb) -> int:
    """The certain sign of a ball (0 only for the exact zero); raises :class:`Undecided` otherwise."""
    if x.is_zero():
        return 0
    if x > 0:
        return 1
    if x < 0:
        return -1
    raise Undecided(f"sign of {x.str(radius=True)} is not certain")


def _truth(x: arb) -> bool:
    s = sign_of(x)
    return s != 0


_UNARY: dict[type, Callable[[arb], arb]] = {
    sp.exp: arb.exp, sp.log: arb.log, sp.sin: arb.sin, sp.cos: arb.cos, sp.tan: arb.tan,
    sp.asin: arb.asin, sp.acos: arb.acos, sp.atan: arb.atan, sp.sinh: arb.sinh, sp.cosh: arb.cosh,
    sp.tanh: arb.tanh, sp.Abs: abs, sp.sign: lambda x: arb(sign_of(x)),
}


def compile_sympy(expr: sp.Basic, symbols: Sequence[sp.Symbol]) -> ArbFn:
    """``f(*balls)`` enclosing ``expr`` with ``symbols`` bound to the balls, in order."""
    prog = compile_program([expr], symbols)
    return lambda *xs: prog(*xs)[0]


def compile_program(exprs: Sequence[sp.Basic], symbols: Sequence[sp.Symbol]) -> Callable[..., list[arb]]:
    """``f(*balls) -> [ball per expression]``: the expressions as one straight-line program over their
    distinct sub-expressions (each shared node, e.g. an ``exp`` in f and in ∂f/∂x, evaluated once)."""
    slots: dict[sp.Basic, int] = {s: k for k, s in enumerate(symbols)}
    code: list[Callable[[list[arb]], arb]] = []

    def slot(e: sp.Basic) -> int:
        k = slots.get(e)
        if k is None:
            fn = _node(e, slot)
            k = len(symbols) + len(code)
            code.append(fn)
            slots[e] = k
        return k

    outs = [slot(sp.sympify(e)) for e in exprs]

    def run(*xs: arb) -> list[arb]:
        if len(xs) != len(symbols):
            raise ValueError(f"ball program: {len(xs)} arguments, {len(symbols)} symbols")
        v: list[arb] = list(xs)
        for fn in code:
            v.append(fn(v))
        return [v[k] for k in outs]

    return run


def _node(e: sp.Basic, slot: Callable[[sp.Basic], int]) -> Callable[[list[arb]], arb]:  # noqa: C901
    if e.is_Symbol:
        raise KeyError(f"ball: free symbol {e} not bound")
    if e.is_Number or e.is_NumberSymbol:
        c = _number(e)
        return lambda v: c
    if e.is_Add or e.is_Mul:
        ks = [slot(a) for a in e.args]
        if e.is_Add:
            return lambda v: _sum(v[k] for k in ks)
        return lambda v: _prod(v[k] for k in ks)
    if e.is_Pow:
        b = slot(e.base)
        ex = e.exp
        if ex.is_Integer:
            n = int(ex)
            if n == 2:
                return lambda v: v[b] * v[b]
            if n >= 0:
                return lambda v: v[b] ** n
            return lambda v: 1 / v[b] ** (-n)
        if ex == sp.S.Half:
            return lambda v: v[b].sqrt()
        p = slot(ex)
        return lambda v: v[b] ** v[p]
    if isinstance(e, (sp.Min, sp.Max)):
        ks = [slot(a) for a in e.args]
        pick = arb.min if isinstance(e, sp.Min) else arb.max

        def minmax(v: list[arb]) -> arb:
            out = v[ks[0]]
            for k in ks[1:]:
                out = pick(out, v[k])
            return out
        return minmax
    if isinstance(e, sp.Piecewise):
        branches = [(slot(val), _condition(c, slot)) for val, c in e.args]

        def piecewise(v: list[arb]) -> arb:
            for k, cond in branches:
                if cond(v):
                    return v[k]
            raise Undecided("Piecewise: no branch applies")
        return piecewise
    for kind, fn in _UNARY.items():
        if isinstance(e, kind):
            a = slot(e.args[0])
            return lambda v, fn=fn: fn(v[a])
    raise TypeError(f"ball: unsupported SymPy node {type(e).__name__}: {e}")


def _condition(c: sp.Basic, slot: Callable[[sp.Basic], int]) -> Callable[[list[arb]], bool]:
    if c is sp.true:
        return lambda v: True
    if isinstance(c, sp.Rel):
        d = slot(c.lhs - c.rhs)
        rel = type(c)

        def test(v: list[arb]) -> bool:
            s = sign_of(v[d])
            return {sp.StrictLessThan: s < 0, sp.LessThan: s <= 0, sp.StrictGreaterThan: s > 0,
                    sp.GreaterThan: s >= 0, sp.Eq: s == 0, sp.Ne: s != 0}[rel]
        return test
    raise TypeError(f"ball: unsupported condition {c}")


def _sum(items) -> arb:
    out = arb(0)
    for x in items:
        out += x
    return out


def _prod(items) -> arb:
    out = arb(1)
    for x in items:
        out *= x
    return out


# --------------------------------------------------------------------------------------------------
# CasADi SX instruction tapes


def _cmp(x: arb, y: arb, op: str) -> arb:
    s = sign_of(x - y)
    return arb(int({"lt": s < 0, "le": s <= 0, "eq": s == 0, "ne": s != 0}[op]))


def _pow(x: arb, y: arb) -> arb:
    if y.is_exact() and y.is_integer():
        n = int(y.unique_fmpz())
        return x**n if n >= 0 else 1 / x ** (-n)
    return x**y


_TAPE_BINARY: dict[int, Callable[[arb, arb], arb]] = {
    ca.OP_ADD: lambda x, y: x + y, ca.OP_SUB: lambda x, y: x - y, ca.OP_MUL: lambda x, y: x * y,
    ca.OP_DIV: lambda x, y: x / y, ca.OP_POW: _pow, ca.OP_CONSTPOW: _pow,
    ca.OP_FMIN: arb.min, ca.OP_FMAX: arb.max, ca.OP_ATAN2: arb.atan2,
    ca.OP_LT: lambda x, y: _cmp(x, y, "lt"), ca.OP_LE: lambda x, y: _cmp(x, y, "le"),
    ca.OP_EQ: lambda x, y: _cmp(x, y, "eq"), ca.OP_NE: lambda x, y: _cmp(x, y, "ne"),
    ca.OP_AND: lambda x, y: arb(int(_truth(x) and _truth(y))),
    ca.OP_OR: lambda x, y: arb(int(_truth(x) or _truth(y))),
    ca.OP_IF_ELSE_ZERO: lambda c, x: x if _truth(c) else arb(0),
    ca.OP_COPYSIGN: lambda x, y: abs(x) * (-1 if sign_of(y) < 0 else 1),
}

_TAPE_UNARY: dict[int, Callable[[arb], arb]] = {
    ca.OP_ASSIGN: lambda x: x, ca.OP_NEG: lambda x: -x, ca.OP_EXP: arb.exp, ca.OP_LOG: arb.log,
    ca.OP_EXPM1: arb.expm1, ca.OP_LOG1P: arb.log1p,
    ca.OP_SQRT: arb.sqrt, ca.OP_SQ: lambda x: x * x, ca.OP_TWICE: lambda x: 2 * x, ca.OP_INV: lambda x: 1 / x,
    ca.OP_SIN: arb.sin, ca.OP_COS: arb.cos, ca.OP_TAN: arb.tan, ca.OP_ASIN: arb.asin, ca.OP_ACOS: arb.acos,
    ca.OP_ATAN: arb.atan, ca.OP_SINH: arb.sinh, ca.OP_COSH: arb.cosh, ca.OP_TANH: arb.tanh,
    ca.OP_FABS: abs, ca.OP_SIGN: lambda x: arb(sign_of(x)), ca.OP_NOT: lambda x: arb(int(not _truth(x))),
}


def eval_casadi_tape(fn: ca.Function, inputs: Sequence[Sequence[arb]]) -> list[list[list[arb]]]:
    """Run the SX instruction tape of ``fn`` on ball inputs (one flat list per input, column-major
    nonzeros). Returns each output as a dense nested list ``[row][col]``; structural zeros are exact 0."""
    if not fn.is_a("SXFunction"):
        raise TypeError("eval_casadi_tape needs an SX function (call .expand() first)")
    work: list[arb] = [arb(0)] * fn.sz_w()
    outs = [[[arb(0)] * fn.size2_out(k) for _ in range(fn.size1_out(k))] for k in range(fn.n_out())]
    sparsity = [fn.sparsity_out(k).get_triplet() for k in range(fn.n_out())]
    for k in range(fn.n_instructions()):
        op = fn.instruction_id(k)
        i = fn.instruction_input(k)
        o = fn.instruction_output(k)
        if op == ca.OP_INPUT:
            work[o[0]] = inputs[i[0]][i[1]]
        elif op == ca.OP_OUTPUT:
            rows, cols = sparsity[o[0]]
            outs[o[0]][rows[o[1]]][cols[o[1]]] = work[i[0]]
        elif op == ca.OP_CONST:
            work[o[0]] = to_arb(float(fn.instruction_constant(k)))
        elif op in _TAPE_BINARY:
            work[o[0]] = _TAPE_BINARY[op](work[i[0]], work[i[1]])
        elif op in _TAPE_UNARY:
            work[o[0]] = _TAPE_UNARY[op](work[i[0]])
        else:
            raise TypeError(f"eval_casadi_tape: unsupported CasADi operation {op}")
    return outs


class precision:
    """Context manager: ``with precision(128): ...`` sets the working precision of flint (bits)."""

    def __init__(self, bits: int) -> None:
        self.bits = bits
        self._saved = ctx.prec

    def __enter__(self) -> precision:
        self._saved = ctx.prec
        ctx.prec = self.bits
        return self

    def __exit__(self, *exc: object) -> None:
        ctx.prec = self._saved
