"""Accuracy of generated code: a high-precision oracle and rounding-error bounds.

- :func:`mp_evaluate` evaluates an IR function with mpmath at 50 digits: the math, independent of
  every printer (the oracle the generated C and NumPy are compared with).
- :func:`error_bound` is a first-order running rounding-error analysis of the same expressions in a
  given unit roundoff u (2⁻⁵³ double, 2⁻²⁴ single): each operation contributes its rounding (sums
  γ_{k−1}Σ|xᵢ|, products (k−1)u|v|, libm calls ``LIB_U``·u|v|, representation error of each literal)
  and propagates its operands' bounds through its derivative (|∂f/∂x|·εₓ); sgn jumps (bound 2) only
  where its argument is within its own bound of 0. Tolerances built on it are therefore justified by
  the conditioning of each formula at each sample, not tuned to pass.

The inputs are given as numbers (a back end never sees the spec): the physical samples the tests and the
manifest's budgets use come from :mod:`mrm_codegen.pipeline.inputs`.
"""

from __future__ import annotations

from collections.abc import Sequence

import mpmath
import numpy as np
import sympy as sp

from mrm_codegen.backends import exp_bound, tan_bound
from mrm_codegen.options import MathLib, Precision
from mrm_codegen.symbolic.interpret import Interpreter, unary
from mrm_codegen.symbolic.ir import Function

U_DOUBLE = 2.0**-53
U_SINGLE = 2.0**-24
#: libm error allowance in units of u (4u = 2 ulp): glibc's exp/tan/atan (double and float) are < 1 ulp;
#: NumPy's SIMD loops are documented within a few ulp
LIB_U = 8.0


def precision_of(u: float) -> Precision:
    """The format whose unit roundoff is ``u`` (the budgets are parameterised by u)."""
    return Precision.DOUBLE if u == U_DOUBLE else Precision.SINGLE


def library_u(name: str, u: float, math: MathLib | str = MathLib.LIBM) -> float:
    """Relative error allowance of one library call ``name`` in unit roundoff ``u`` (times |f(a)|):
    ``LIB_U``·u, or with ``math = "kernels"`` the generated kernels' proven bounds: ``exp``
    (:func:`mrm_codegen.backends.exp_bound.bound_u`; its subnormal half-ulp is the ``eta`` every call adds) and
    ``tan`` for arguments within :func:`mrm_codegen.backends.tan_bound.domain` (beyond it the kernel calls
    libm: a caller with such an argument uses ``LIB_U``, see :func:`tan_u`)."""
    if MathLib.parse(math, "math") is MathLib.KERNELS and name in ("exp", "tan"):
        return (exp_bound if name == "exp" else tan_bound).bound_u(precision_of(u)) * u
    return LIB_U * u


def tan_u(a: np.ndarray, u: float, math: str = "libm") -> np.ndarray:
    """The allowance of a tan call at argument(s) ``a``: the kernel's bound inside its proven domain,
    ``LIB_U``·u outside (the kernel's libm path)."""
    inside = np.abs(a) <= tan_bound.domain(precision_of(u))
    return np.where(inside, library_u("tan", u, math), LIB_U * u)
#: absolute error of one rounding at the bottom of the range (gradual underflow), per precision
_ETA = {U_DOUBLE: 2.0**-1074, U_SINGLE: 2.0**-149}


# ---------------------------------------------------------------------------------------------
# oracle


class _Mp(Interpreter[mpmath.mpf]):
    """The IR's operators in mpmath at the working precision (the caller's ``workdps``)."""

    NAME = "mp oracle"

    def op_Number(self, e: sp.Expr) -> mpmath.mpf:
        if e.is_Integer:
            return mpmath.mpf(int(e))
        if e.is_Rational:
            return mpmath.mpf(int(e.p)) / int(e.q)  # type: ignore[attr-defined]
        if e.is_Float:
            return mpmath.mpf(str(e))
        return +mpmath.pi  # the one NumberSymbol of the operator set, at the working precision

    def op_Add(self, e: sp.Add) -> mpmath.mpf:
        return mpmath.fsum([self(a) for a in e.args])

    def op_Mul(self, e: sp.Mul) -> mpmath.mpf:
        return mpmath.fprod([self(a) for a in e.args])

    def op_Pow(self, e: sp.Pow) -> mpmath.mpf:
        b, x = self(e.base), self(e.exp)
        if e.exp.is_Integer:
            return b ** int(e.exp)
        if e.exp == sp.Rational(1, 2):
            return mpmath.sqrt(b)
        return mpmath.power(b, x)

    op_Abs = unary(abs)
    op_floor = unary(mpmath.floor)
    op_sign = unary(lambda x: mpmath.mpf(mpmath.sign(x)))

    def op_Min(self, e: sp.Min) -> mpmath.mpf:
        return min(self(a) for a in e.args)

    def op_Max(self, e: sp.Max) -> mpmath.mpf:
        return max(self(a) for a in e.args)

    op_exp, op_log, op_sin, op_cos = unary(mpmath.exp), unary(mpmath.log), unary(mpmath.sin), unary(mpmath.cos)
    op_tan, op_atan, op_tanh = unary(mpmath.tan), unary(mpmath.atan), unary(mpmath.tanh)


def _mp_inputs(inputs: Sequence[Sequence[float]]) -> list[list[mpmath.mpf]]:
    return [[mpmath.mpf(float(v)) for v in vals] for vals in inputs]


def mp_evaluate(fn: Function, inputs: Sequence[Sequence[float]], dps: int = 50) -> list[list[mpmath.mpf]]:
    """Outputs of ``fn`` for one sample (one 1-D sequence per input port), evaluated at ``dps`` digits."""
    with mpmath.workdps(dps):
        return _Mp().run(fn, _mp_inputs(inputs))


def mp_intermediates(fn: Function, inputs: Sequence[Sequence[float]], dps: int = 50) -> dict[str, mpmath.mpf]:
    """Every input and IR intermediate of ``fn`` by name, for one sample, at ``dps`` digits."""
    with mpmath.workdps(dps):
        ev = _Mp()
        ev.run(fn, _mp_inputs(inputs))
        return {str(k): v for k, v in ev.env.items()}


# ---------------------------------------------------------------------------------------------
# rounding-error bound


def _const(c: sp.Expr, u: float) -> tuple[float, float]:
    """Value of a literal and its representation error once rounded to the precision of ``u``."""
    exact = sp.N(c, 40)
    v = float(exact)
    r = float(np.float32(v)) if u == U_SINGLE else v
    return r, abs(float(sp.N(c - sp.Rational(r), 30)))


def error_bound(fn: Function, inputs: Sequence[np.ndarray], u: float, input_rel: float = 0.0,
                math: str = "libm") -> tuple[list[np.ndarray], list[np.ndarray]]:
    """(values, bounds) per output port, arrays (batch, size): first-order bound on |computed − exact|.

    ``inputs`` are arrays (batch, size) per input port; ``input_rel`` is the relative error each input
    carries (u for inputs rounded to single precision, else 0); ``math``: see :func:`library_u`.
    """
    batch = np.asarray(inputs[0]).reshape(-1, fn.inputs[0].size).shape[0]
    ins = []
    for port, arr in zip(fn.inputs, inputs, strict=True):
        a = np.asarray(arr, dtype=np.float64).reshape(batch, port.size)
        ins.append([(a[:, k], input_rel * np.abs(a[:, k])) for k in range(port.size)])
    with np.errstate(all="ignore"):
        outs = _Bound(u, _ETA.get(u, 0.0), math).run(fn, ins)
        vals = [np.stack([np.broadcast_to(v, (batch,)) for v, _ in pairs], axis=-1) for pairs in outs]
        errs = [np.stack([np.broadcast_to(e, (batch,)) for _, e in pairs], axis=-1) for pairs in outs]
    return vals, errs


class _Bound(Interpreter[tuple]):
    """(value, first-order error bound) of each node in unit roundoff ``u`` (see the module)."""

    NAME = "error bound"
    FOLD_NUMBERS = True  # a numeric factor is one literal, rounded once, as the printers write it

    def __init__(self, u: float, eta: float, math: str = "libm") -> None:
        super().__init__()
        self.u, self.eta, self.math = u, eta, math

    def op_Number(self, e: sp.Expr) -> tuple:
        return _const(e, self.u)

    def op_Add(self, e: sp.Add) -> tuple:
        u, eta = self.u, self.eta
        terms = [self(a) for a in e.args]
        v = sum(t[0] for t in terms)
        mag = sum(np.abs(t[0]) for t in terms)
        return (v, sum(t[1] for t in terms) + (len(terms) - 1) * (u * mag + eta))

    def op_Mul(self, e: sp.Mul) -> tuple:
        u, eta = self.u, self.eta
        numeric = sp.Mul(*[a for a in e.args if a.is_number])
        factors = [self(a) for a in e.args if not a.is_number]
        if abs(numeric) != 1:
            factors.append(_const(numeric, u))
        elif numeric == -1:
            factors.append((-1.0, 0.0))
        v = _product([f[0] for f in factors])
        err = 0.0
        for k, (_, fe) in enumerate(factors):
            err = err + fe * _product([np.abs(f[0]) for j, f in enumerate(factors) if j != k])
        n_round = sum(1 for f in factors if not (np.isscalar(f[0]) and abs(f[0]) == 1.0)) - 1
        return (v, err + max(n_round, 0) * (u * np.abs(v) + eta))

    def op_Pow(self, e: sp.Pow) -> tuple:
        u, eta = self.u, self.eta
        b, be = self(e.base)
        x = e.exp
        if x.is_Integer:
            n = int(x)
            v = b**n
            m = abs(n)
            deriv = m * np.abs(b) ** (n - 1)
            return (v, deriv * be + (m - 1 if n > 0 else m) * (u * np.abs(v) + eta))
        if x == sp.Rational(1, 2):
            v = np.sqrt(b)
            prop = np.where(b > 0, be / (2 * np.sqrt(np.where(b > 0, b, 1.0))), np.inf)
            return (v, np.minimum(prop, np.sqrt(be)) + u * np.abs(v) + eta)
        raise NotImplementedError(f"error bound of {e}")

    def op_Abs(self, e: sp.Abs) -> tuple:
        a, ae = self(e.args[0])
        return (np.abs(a), ae)

    def op_sign(self, e: sp.sign) -> tuple:
        a, ae = self(e.args[0])
        return (np.sign(a), np.where((ae == 0) | (np.abs(a) > ae), 0.0, 2.0))

    def op_floor(self, e: sp.floor) -> tuple:
        # exact in floating point; the exact argument lies within ae of a, so floor jumps at most by
        # the integers between a - ae and a + ae
        a, ae = self(e.args[0])
        v = np.floor(a)
        return (v, np.maximum(np.floor(a + ae) - v, v - np.floor(a - ae)))

    def op_Min(self, e: sp.Expr) -> tuple:  # and Max
        parts = [self(a) for a in e.args]
        f = np.minimum if isinstance(e, sp.Min) else np.maximum
        v = parts[0][0]
        err = parts[0][1]
        for pv, pe in parts[1:]:
            v = f(v, pv)
            err = np.maximum(err, pe)
        return (v, err)

    op_Max = op_Min

    def op_exp(self, e: sp.Expr) -> tuple:  # and every other library call: f(a), |f'(a)|·ae, its rounding
        a, ae = self(e.args[0])
        name = type(e).__name__
        v = _LIBM[name](a)
        prop = {"exp": lambda: np.abs(v) * np.expm1(ae), "log": lambda: ae / np.abs(a),
                "sin": lambda: np.abs(np.cos(a)) * ae, "cos": lambda: np.abs(np.sin(a)) * ae,
                "tan": lambda: (1 + v * v) * ae, "atan": lambda: ae / (1 + a * a),
                "tanh": lambda: (1 - v * v) * ae}[name]()
        lib = tan_u(a, self.u, self.math) if name == "tan" else library_u(name, self.u, self.math)
        return (v, prop + lib * np.abs(v) + self.eta)

    op_log = op_sin = op_cos = op_tan = op_atan = op_tanh = op_exp


_LIBM = {"exp": np.exp, "log": np.log, "sin": np.sin, "cos": np.cos, "tan": np.tan, "atan": np.arctan,
         "tanh": np.tanh}


def _product(xs: list) -> np.ndarray | float:
    r: np.ndarray | float = 1.0
    for x in xs:
        r = r * x
    return r


def tolerance(bound: np.ndarray, reference: np.ndarray, u: float) -> np.ndarray:
    """rtol·|ref| + atol with rtol = 4u (the final rounding, twice) and atol = 2·bound: the factor 2
    covers the second-order terms the first-order analysis drops."""
    return 4 * u * np.abs(reference) + 2 * bound
