"""Automatic translation of an IR :class:`~mrm_codegen.symbolic.ir.Function` into a ``casadi.Function`` (SX).

This is the derived second representation of the controller: it is built by walking the SymPy
expression trees of the IR body, never written by hand, and is used for Jacobians and linearisation
(``mrm_codegen.verify``) and as the CasADi CodeGenerator baseline. Inputs and outputs are named as
the IR ports, one dense column vector per port.

Supported SymPy nodes: one rule per operator of the IR (:mod:`mrm_codegen.symbolic.operators`) and,
for expressions that are not IR Functions, E, ±∞, asin, acos, atan2, sinh, cosh, ceiling and
Piecewise with relational/boolean conditions. Anything else raises :class:`TypeError` naming it, so a
new operator in the symbolic source cannot be silently mistranslated.

Conventions that matter for derivatives (CasADi's, stated here because linearisations rely on them):
``sign`` and ``floor`` have derivative 0, ``Abs`` has derivative ``sign(x)`` (0 at 0), ``Min``/``Max``
differentiate the selected branch.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import casadi as ca
import numpy as np
import sympy as sp

from mrm_codegen.symbolic.interpret import Interpreter
from mrm_codegen.symbolic.ir import Function

SX = ca.SX

#: outside the IR's operator set: for expressions that are not IR Functions (tests, verify/'s plant torsion)
_EXTRA_UNARY: dict[type, Callable[[SX], SX]] = {
    sp.asin: ca.asin, sp.acos: ca.acos, sp.sinh: ca.sinh, sp.cosh: ca.cosh, sp.ceiling: ca.ceil,
}

_RELATIONAL: dict[type, Callable[[SX, SX], SX]] = {
    sp.StrictLessThan: lambda a, b: a < b, sp.LessThan: lambda a, b: a <= b,
    sp.StrictGreaterThan: lambda a, b: a > b, sp.GreaterThan: lambda a, b: a >= b,
    sp.Eq: lambda a, b: a == b, sp.Ne: lambda a, b: a != b,
}


class ExprTranslator(Interpreter[SX]):
    """Translate SymPy expressions to CasADi SX, given the SX value of every free symbol: one rule per
    IR operator, and :meth:`extension` for the nodes of non-IR expressions.

    Sub-expressions are memoised, so a node shared by several assignments is built once.
    """

    NAME = "to_casadi"

    def __init__(self, env: Mapping[sp.Symbol, SX] | None = None) -> None:
        super().__init__()
        for k, v in (env or {}).items():
            self.bind(k, v)

    def op_Number(self, e: sp.Expr) -> SX:
        return SX(float(e))

    def op_Add(self, e: sp.Add) -> SX:
        return _fold(lambda a, b: a + b, [self(a) for a in e.args])

    def op_Mul(self, e: sp.Mul) -> SX:
        return self._mul(e)

    def op_Pow(self, e: sp.Pow) -> SX:
        return self._pow(e)

    def op_Min(self, e: sp.Min) -> SX:
        return _fold(ca.fmin, [self(a) for a in e.args])

    def op_Max(self, e: sp.Max) -> SX:
        return _fold(ca.fmax, [self(a) for a in e.args])

    def _unary(self, f: Callable[[SX], SX], e: sp.Basic) -> SX:
        return f(self(e.args[0]))

    def op_exp(self, e: sp.Expr) -> SX:
        return self._unary(ca.exp, e)

    def op_log(self, e: sp.Expr) -> SX:
        return self._unary(ca.log, e)

    def op_sin(self, e: sp.Expr) -> SX:
        return self._unary(ca.sin, e)

    def op_cos(self, e: sp.Expr) -> SX:
        return self._unary(ca.cos, e)

    def op_tan(self, e: sp.Expr) -> SX:
        return self._unary(ca.tan, e)

    def op_atan(self, e: sp.Expr) -> SX:
        return self._unary(ca.atan, e)

    def op_tanh(self, e: sp.Expr) -> SX:
        return self._unary(ca.tanh, e)

    def op_Abs(self, e: sp.Expr) -> SX:
        return self._unary(ca.fabs, e)

    def op_sign(self, e: sp.Expr) -> SX:
        return self._unary(ca.sign, e)

    def op_floor(self, e: sp.Expr) -> SX:
        return self._unary(ca.floor, e)

    def extension(self, e: sp.Basic) -> SX:  # noqa: C901 - one branch per node kind
        if e is sp.true:
            return SX(1.0)
        if e is sp.false:
            return SX(0.0)
        if e.is_Number or e.is_NumberSymbol:
            if e is sp.nan:
                raise TypeError("to_casadi: NaN constant in the symbolic source")
            if e is sp.oo:
                return SX(ca.inf)
            if e is sp.S.NegativeInfinity:
                return SX(-ca.inf)
            return SX(float(e))
        if isinstance(e, sp.atan2):
            return ca.atan2(self(e.args[0]), self(e.args[1]))
        if isinstance(e, sp.Piecewise):
            return self._piecewise(e)
        if isinstance(e, sp.Rel):
            for kind, op in _RELATIONAL.items():
                if isinstance(e, kind):
                    return op(self(e.lhs), self(e.rhs))
        if isinstance(e, sp.And):
            return _fold(ca.logic_and, [self(a) for a in e.args])
        if isinstance(e, sp.Or):
            return _fold(ca.logic_or, [self(a) for a in e.args])
        if isinstance(e, sp.Not):
            return ca.logic_not(self(e.args[0]))
        for kind, fn in _EXTRA_UNARY.items():
            if isinstance(e, kind):
                return fn(self(e.args[0]))
        raise TypeError(f"to_casadi: unsupported SymPy node {type(e).__name__}: {e}")

    def _mul(self, e: sp.Mul) -> SX:
        num: list[SX] = []
        den: list[SX] = []
        for a in e.args:
            # x**-1 factors become divisions (CasADi's x/y is one rounding, x*(1/y) two)
            if a.is_Pow and a.exp.is_Integer and a.exp < 0:
                den.append(self(a.base ** (-a.exp)))
            else:
                num.append(self(a))
        out = num[0] if num else SX(1.0)
        for a in num[1:]:
            out = out * a
        for d in den:
            out = out / d
        return out

    def _pow(self, e: sp.Pow) -> SX:
        base, ex = e.base, e.exp
        if ex.is_Integer:
            n = int(ex)
            b = self(base)
            if n == 1:
                return b
            if n == -1:
                return 1.0 / b
            if n == 2:
                return b**2  # CasADi simplifies to sq(b)
            if n < 0:
                return 1.0 / ca.constpow(b, float(-n))
            return ca.constpow(b, float(n))
        if ex == sp.S.Half:
            return ca.sqrt(self(base))
        if ex == -sp.S.Half:
            return 1.0 / ca.sqrt(self(base))
        if ex.is_Number:
            return ca.constpow(self(base), float(ex))
        if base is sp.E:
            return ca.exp(self(ex))
        return ca.power(self(base), self(ex))

    def _piecewise(self, e: sp.Piecewise) -> SX:
        # Piecewise((v1, c1), (v2, c2), ..., (vn, True)): the first true condition wins
        out: SX | None = None
        for value, cond in reversed(e.args):
            v = self(value)
            if out is None:
                if cond is not sp.true:
                    raise TypeError(f"to_casadi: Piecewise without a default branch: {e}")
                out = v
            else:
                out = ca.if_else(self(cond), v, out)
        assert out is not None
        return out


def _fold(op: Callable[[SX, SX], SX], args: Sequence[SX]) -> SX:
    out = args[0]
    for a in args[1:]:
        out = op(out, a)
    return out


def casadi_outputs(fn: Function, inputs: Sequence[SX]) -> list[SX]:
    """The SX outputs of ``fn`` for the given SX input vectors (one per input port, in order).

    The inputs may be any SX expressions, which composes ``fn`` with other maps (e.g. a plant) without
    going through a ``casadi.Function`` call.
    """
    if len(inputs) != len(fn.inputs):
        raise ValueError(f"{fn.name}: {len(inputs)} inputs given, {len(fn.inputs)} ports")
    for port, x in zip(fn.inputs, inputs, strict=True):
        if x.numel() != port.size:
            raise ValueError(f"{fn.name}: input {port.name} has {x.numel()} elements, expected {port.size}")
    outs = ExprTranslator().run(fn, [[x[k] for k in range(x.numel())] for x in inputs])
    return [ca.vertcat(*o) if o else SX(0, 1) for o in outs]


def to_casadi(fn: Function) -> ca.Function:
    """``fn`` as a ``casadi.Function`` with SX inputs/outputs named as its ports."""
    ins = [SX.sym(port.name, port.size) for port in fn.inputs]
    outs = casadi_outputs(fn, ins)
    return ca.Function(fn.name, ins, outs, [p.name for p in fn.inputs], [p.name for p in fn.outputs])


def jacobian_function(fn: ca.Function, output: str, input_: str) -> ca.Function:
    """``d output / d input`` of a translated function, as a ``casadi.Function`` of all its inputs."""
    ins = [SX.sym(fn.name_in(k), fn.size1_in(k)) for k in range(fn.n_in())]
    outs = fn.call(ins)
    out = outs[fn.index_out(output)]
    x = ins[fn.index_in(input_)]
    return ca.Function(f"jac_{output}_{input_}", ins, [ca.jacobian(out, x)], [fn.name_in(k) for k in range(fn.n_in())],
                       [f"d_{output}_d_{input_}"])


def batched(fn: Function) -> Callable[..., list[np.ndarray]]:
    """``fn`` evaluated numerically by CasADi's SX virtual machine, over a batch.

    The callable takes one array per input port, shape (size,) or (batch, size) (arrays with a leading 1
    broadcast), and returns one array per output port with the same leading shape. It is the Python
    simulation's plant: a straight-line NumPy function of the same IR pays NumPy's per-call overhead on
    every one of its few-element operations (about 1 µs each, 10 ms per RK4 step of the 2-joint plant),
    CasADi's VM a few ns per operation. Non-finite values never raise (the divergence diagnosis re-runs the
    plant through NaN); they follow IEEE arithmetic except where CasADi's SX simplified the expression
    while building it (x − x → 0, 0·x → 0, whatever x holds).
    """
    f = to_casadi(fn)
    maps: dict[int, ca.Function] = {}

    def call(*inputs: np.ndarray) -> list[np.ndarray]:
        arrs = [np.asarray(a, dtype=float) for a in inputs]
        single = all(a.ndim == 1 for a in arrs)
        rows = [a.reshape(1, -1) if a.ndim == 1 else a for a in arrs]
        b = max(r.shape[0] for r in rows)
        if b == 1:
            outs = f.call([r[0] for r in rows])
        else:
            fm = maps.get(b) or maps.setdefault(b, f.map(b))
            outs = fm.call([np.broadcast_to(r, (b, r.shape[1])).T for r in rows])
        res = [np.array(o, dtype=float).T.reshape(b, -1) for o in outs]
        return [r[0] for r in res] if single else res

    return call
