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

from mrm_codegen.symbolic.ir import Function

U_DOUBLE = 2.0**-53
U_SINGLE = 2.0**-24
#: libm error allowance in units of u (4u = 2 ulp): glibc's exp/tan/atan (double and float) are < 1 ulp;
#: NumPy's SIMD loops are documented within a few ulp
LIB_U = 8.0
#: absolute error of one rounding at the bottom of the range (gradual underflow), per precision
_ETA = {U_DOUBLE: 2.0**-1074, U_SINGLE: 2.0**-149}


# ---------------------------------------------------------------------------------------------
# oracle


def mp_evaluate(fn: Function, inputs: Sequence[Sequence[float]], dps: int = 50) -> list[list[mpmath.mpf]]:
    """Outputs of ``fn`` for one sample (one 1-D sequence per input port), evaluated at ``dps`` digits."""
    with mpmath.workdps(dps):
        env: dict[sp.Symbol, mpmath.mpf] = {}
        for port, vals in zip(fn.inputs, inputs, strict=True):
            for sym, v in zip(port.values, vals, strict=True):
                env[sym] = mpmath.mpf(float(v))
        for a in fn.body:
            env[a.target] = _mp(a.expr, env, {})
        return [[_mp(sp.sympify(v), env, {}) for v in p.values] for p in fn.outputs]


def mp_intermediates(fn: Function, inputs: Sequence[Sequence[float]], dps: int = 50) -> dict[str, mpmath.mpf]:
    """Every input and IR intermediate of ``fn`` by name, for one sample, at ``dps`` digits."""
    with mpmath.workdps(dps):
        env: dict[sp.Symbol, mpmath.mpf] = {}
        for port, vals in zip(fn.inputs, inputs, strict=True):
            for sym, v in zip(port.values, vals, strict=True):
                env[sym] = mpmath.mpf(float(v))
        for a in fn.body:
            env[a.target] = _mp(a.expr, env, {})
        return {str(k): v for k, v in env.items()}


def _mp(e: sp.Expr, env: dict, memo: dict):
    if e in memo:
        return memo[e]
    if e.is_Symbol:
        r = env[e]
    elif e.is_Integer:
        r = mpmath.mpf(int(e))
    elif e.is_Rational:
        r = mpmath.mpf(int(e.p)) / int(e.q)
    elif e.is_Float:
        r = mpmath.mpf(str(e))
    elif e is sp.pi:
        r = +mpmath.pi
    elif e is sp.E:
        r = mpmath.e
    else:
        args = [_mp(a, env, memo) for a in e.args]
        if e.is_Add:
            r = mpmath.fsum(args)
        elif e.is_Mul:
            r = mpmath.fprod(args)
        elif e.is_Pow:
            b, x = args
            if e.exp.is_Integer:
                r = b ** int(e.exp)
            elif e.exp == sp.Rational(1, 2):
                r = mpmath.sqrt(b)
            else:
                r = mpmath.power(b, x)
        elif isinstance(e, sp.Abs):
            r = abs(args[0])
        elif isinstance(e, sp.sign):
            r = mpmath.mpf(mpmath.sign(args[0]))
        elif isinstance(e, sp.Min):
            r = min(args)
        elif isinstance(e, sp.Max):
            r = max(args)
        else:
            name = type(e).__name__
            r = {"exp": mpmath.exp, "tan": mpmath.tan, "atan": mpmath.atan, "tanh": mpmath.tanh,
                 "sin": mpmath.sin, "cos": mpmath.cos, "log": mpmath.log}[name](args[0])
    memo[e] = r
    return r


# ---------------------------------------------------------------------------------------------
# rounding-error bound


def _const(c: sp.Expr, u: float) -> tuple[float, float]:
    """Value of a literal and its representation error once rounded to the precision of ``u``."""
    exact = sp.N(c, 40)
    v = float(exact)
    r = float(np.float32(v)) if u == U_SINGLE else v
    return r, abs(float(sp.N(c - sp.Rational(r), 30)))


def error_bound(fn: Function, inputs: Sequence[np.ndarray], u: float, input_rel: float = 0.0
                ) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """(values, bounds) per output port, arrays (batch, size): first-order bound on |computed − exact|.

    ``inputs`` are arrays (batch, size) per input port; ``input_rel`` is the relative error each input
    carries (u for inputs rounded to single precision, else 0).
    """
    eta = _ETA.get(u, 0.0)
    batch = np.asarray(inputs[0]).reshape(-1, fn.inputs[0].size).shape[0]
    env: dict[sp.Symbol, tuple[np.ndarray, np.ndarray]] = {}
    for port, arr in zip(fn.inputs, inputs, strict=True):
        a = np.asarray(arr, dtype=np.float64).reshape(batch, port.size)
        for k, sym in enumerate(port.values):
            env[sym] = (a[:, k], input_rel * np.abs(a[:, k]))
    with np.errstate(all="ignore"):
        for asg in fn.body:
            env[asg.target] = _bound(asg.expr, env, {}, u, eta)
        vals, errs = [], []
        for p in fn.outputs:
            pairs = [_bound(sp.sympify(v), env, {}, u, eta) for v in p.values]
            vals.append(np.stack([np.broadcast_to(v, (batch,)) for v, _ in pairs], axis=-1))
            errs.append(np.stack([np.broadcast_to(e, (batch,)) for _, e in pairs], axis=-1))
    return vals, errs


def _bound(e: sp.Expr, env: dict, memo: dict, u: float, eta: float):
    if e in memo:
        return memo[e]
    if e.is_Symbol:
        r = env[e]
    elif e.is_number:
        r = _const(e, u)
    elif e.is_Add:
        terms = [_bound(a, env, memo, u, eta) for a in e.args]
        v = sum(t[0] for t in terms)
        mag = sum(np.abs(t[0]) for t in terms)
        r = (v, sum(t[1] for t in terms) + (len(terms) - 1) * (u * mag + eta))
    elif e.is_Mul:
        numeric = sp.Mul(*[a for a in e.args if a.is_number])
        factors = [_bound(a, env, memo, u, eta) for a in e.args if not a.is_number]
        if abs(numeric) != 1:
            factors.append(_const(numeric, u))
        elif numeric == -1:
            factors.append((-1.0, 0.0))
        v = _product([f[0] for f in factors])
        err = 0.0
        for k, (_, fe) in enumerate(factors):
            err = err + fe * _product([np.abs(f[0]) for j, f in enumerate(factors) if j != k])
        n_round = sum(1 for f in factors if not (np.isscalar(f[0]) and abs(f[0]) == 1.0)) - 1
        r = (v, err + max(n_round, 0) * (u * np.abs(v) + eta))
    elif e.is_Pow:
        b, be = _bound(e.base, env, memo, u, eta)
        x = e.exp
        if x.is_Integer:
            n = int(x)
            v = b**n
            m = abs(n)
            deriv = m * np.abs(b) ** (n - 1)
            r = (v, deriv * be + (m - 1 if n > 0 else m) * (u * np.abs(v) + eta))
        elif x == sp.Rational(1, 2):
            v = np.sqrt(b)
            prop = np.where(b > 0, be / (2 * np.sqrt(np.where(b > 0, b, 1.0))), np.inf)
            r = (v, np.minimum(prop, np.sqrt(be)) + u * np.abs(v) + eta)
        else:
            raise NotImplementedError(f"error bound of {e}")
    elif isinstance(e, sp.Abs):
        a, ae = _bound(e.args[0], env, memo, u, eta)
        r = (np.abs(a), ae)
    elif isinstance(e, sp.sign):
        a, ae = _bound(e.args[0], env, memo, u, eta)
        r = (np.sign(a), np.where((ae == 0) | (np.abs(a) > ae), 0.0, 2.0))
    elif isinstance(e, (sp.Min, sp.Max)):
        parts = [_bound(a, env, memo, u, eta) for a in e.args]
        f = np.minimum if isinstance(e, sp.Min) else np.maximum
        v = parts[0][0]
        err = parts[0][1]
        for pv, pe in parts[1:]:
            v = f(v, pv)
            err = np.maximum(err, pe)
        r = (v, err)
    else:
        a, ae = _bound(e.args[0], env, memo, u, eta)
        name = type(e).__name__
        if name == "exp":
            v = np.exp(a)
            prop = np.abs(v) * np.expm1(ae)
        elif name == "tan":
            v = np.tan(a)
            prop = (1 + v * v) * ae
        elif name == "atan":
            v = np.arctan(a)
            prop = ae / (1 + a * a)
        elif name == "tanh":
            v = np.tanh(a)
            prop = (1 - v * v) * ae
        else:
            raise NotImplementedError(f"error bound of {name}")
        r = (v, prop + LIB_U * u * np.abs(v) + eta)
    memo[e] = r
    return r


def _product(xs: list) -> np.ndarray | float:
    r: np.ndarray | float = 1.0
    for x in xs:
        r = r * x
    return r


def tolerance(bound: np.ndarray, reference: np.ndarray, u: float) -> np.ndarray:
    """rtol·|ref| + atol with rtol = 4u (the final rounding, twice) and atol = 2·bound: the factor 2
    covers the second-order terms the first-order analysis drops."""
    return 4 * u * np.abs(reference) + 2 * bound
