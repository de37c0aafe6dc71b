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

from mrm_codegen.symbolic.interpret import Compiler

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


#: outside the IR's operator set: for expressions of verify/ that are not IR Functions
_EXTRA_UNARY: dict[type, Callable[[arb], arb]] = {
    sp.asin: arb.asin, sp.acos: arb.acos, sp.sinh: arb.sinh, sp.cosh: arb.cosh,
}


def compile_sympy(expr: sp.Basic, symbols: Sequence[sp.Symbol]) -> ArbFn:
    """``f(*balls)`` enclosing ``expr`` with ``symbols`` bound to the balls, in order."""
    prog = compile_program([expr], symbols)
    return lambda *xs: prog(*xs)[0]


def compile_program(exprs: Sequence[sp.Basic], symbols: Sequence[sp.Symbol]) -> Callable[..., list[arb]]:
    """``f(*balls) -> [ball per expression]``: the expressions as one straight-line program over their
    distinct sub-expressions (each shared node, e.g. an ``exp`` in f and in ∂f/∂x, evaluated once)."""
    rules = _BallRules(symbols)
    return rules.program([rules(sp.sympify(e)) for e in exprs])


def _minmax(pick: Callable[[arb, arb], arb]) -> Callable[..., arb]:
    def f(*xs: arb) -> arb:
        out = xs[0]
        for x in xs[1:]:
            out = pick(out, x)
        return out
    return f


class _BallRules(Compiler):
    """The IR's operators in ball arithmetic: each rule emits one step of the program."""

    NAME = "ball"

    def op_Number(self, e: sp.Expr) -> int:
        return self.constant(_number(e))

    def op_Add(self, e: sp.Add) -> int:
        return self.emit(lambda *xs: _sum(xs), *[self(a) for a in e.args])

    def op_Mul(self, e: sp.Mul) -> int:
        return self.emit(lambda *xs: _prod(xs), *[self(a) for a in e.args])

    def op_Pow(self, e: sp.Pow) -> int:
        b = self(e.base)
        ex = e.exp
        if ex.is_Integer:
            n = int(ex)
            if n == 2:
                return self.emit(lambda x: x * x, b)
            if n >= 0:
                return self.emit(lambda x: x**n, b)
            return self.emit(lambda x: 1 / x ** (-n), b)
        if ex == sp.S.Half:
            return self.emit(lambda x: x.sqrt(), b)
        return self.emit(lambda x, p: x**p, b, self(ex))  # other exponents: derivatives of verify/'s forms

    def op_Min(self, e: sp.Min) -> int:
        return self.emit(_minmax(arb.min), *[self(a) for a in e.args])

    def op_Max(self, e: sp.Max) -> int:
        return self.emit(_minmax(arb.max), *[self(a) for a in e.args])

    def _unary(self, f: Callable[[arb], arb], e: sp.Basic) -> int:
        return self.emit(f, self(e.args[0]))

    def op_exp(self, e: sp.Expr) -> int:
        return self._unary(arb.exp, e)

    def op_log(self, e: sp.Expr) -> int:
        return self._unary(arb.log, e)

    def op_sin(self, e: sp.Expr) -> int:
        return self._unary(arb.sin, e)

    def op_cos(self, e: sp.Expr) -> int:
        return self._unary(arb.cos, e)

    def op_tan(self, e: sp.Expr) -> int:
        return self._unary(arb.tan, e)

    def op_atan(self, e: sp.Expr) -> int:
        return self._unary(arb.atan, e)

    def op_tanh(self, e: sp.Expr) -> int:
        return self._unary(arb.tanh, e)

    def op_Abs(self, e: sp.Expr) -> int:
        return self._unary(abs, e)

    def op_sign(self, e: sp.Expr) -> int:
        return self._unary(lambda x: arb(sign_of(x)), e)

    def op_floor(self, e: sp.Expr) -> int:
        return self._unary(arb.floor, e)  # a ball straddling an integer encloses both floors

    def op_Symbol(self, e: sp.Symbol) -> int:
        if e in self.env:
            return self.env[e]
        raise KeyError(f"ball: free symbol {e} not bound")

    def extension(self, e: sp.Basic) -> int:
        if e.is_Number or e.is_NumberSymbol:  # E and the like
            return self.constant(_number(e))
        if isinstance(e, sp.Piecewise):
            return self._piecewise(e)
        for kind, fn in _EXTRA_UNARY.items():
            if isinstance(e, kind):
                return self._unary(fn, e)
        raise TypeError(f"ball: unsupported SymPy node {type(e).__name__}: {e}")

    def _piecewise(self, e: sp.Piecewise) -> int:
        slots: list[int] = []
        tests: list[Callable[[arb], bool] | None] = []
        for val, c in e.args:
            slots.append(self(val))
            if c is sp.true:
                tests.append(None)
                slots.append(self.constant(arb(0)))
            elif isinstance(c, sp.Rel):
                slots.append(self(c.lhs - c.rhs))
                tests.append(_RELATION[type(c)])
            else:
                raise TypeError(f"ball: unsupported condition {c}")

        def piecewise(*v: arb) -> arb:
            for k, test in enumerate(tests):
                if test is None or test(sign_of(v[2 * k + 1])):
                    return v[2 * k]
            raise Undecided("Piecewise: no branch applies")
        return self.emit(piecewise, *slots)


_RELATION: dict[type, Callable[[int], bool]] = {
    sp.StrictLessThan: lambda s: s < 0, sp.LessThan: lambda s: s <= 0, sp.StrictGreaterThan: lambda s: s > 0,
    sp.GreaterThan: lambda s: s >= 0, sp.Eq: lambda s: s == 0, sp.Ne: lambda s: s != 0,
}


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
