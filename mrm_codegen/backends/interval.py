"""Interval rounding-error analysis: every IR node of a Function gets ``(lo, hi, err)`` over boxes.

This is the interval form of the rounding-error analysis of :mod:`mrm_codegen.backends.accuracy`:
``[lo, hi]`` encloses the node's exact value over the box and ``err`` bounds |computed − exact| at every
point of it. An operation's propagated error is its derivative's supremum over the *hull*
``[lo − err, hi + err]`` (which holds both the exact and the computed operands) times the operands'
errors — the mean-value theorem, so no second-order term is dropped — plus its own rounding:
γ_k = k·u/(1 − k·u) for k roundings of a sum or product (in any order), ``LIB_U``·u for a libm call
(exp: the kernel's proven bound with ``math = "kernels"``),
u and the subnormal spacing for every input and literal. A degenerate box (lo = hi) gives the bound at
one point. Every endpoint computed here in double is widened outward and every error rounded up.
The assumptions (IEEE-754 round to nearest, the libm's accuracy, the printed grouping) are those of
:mod:`mrm_codegen.backends.budget`, which maximises this bound over the input contract.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
import sympy as sp

from mrm_codegen.backends.accuracy import U_DOUBLE, U_SINGLE, library_u
from mrm_codegen.symbolic.interpret import Interpreter
from mrm_codegen.symbolic.ir import Function

#: relative outward widening of an enclosure endpoint after an arithmetic operation (numpy's double
#: arithmetic is correctly rounded, 2^-53; the rest is slack) and after a libm call (a few ulp)
_R_ARITH = 2.0**-50
_R_LIBM = 2.0**-46
_TINY = 2.0**-1000
#: every error bound is rounded up by this factor (a node's formula is a few dozen double operations)
_ERR_UP = 1.0 + 2.0**-40
#: spacing of the subnormal numbers: the absolute error of one rounding near zero is at most half of it
ETA = {U_DOUBLE: 2.0**-1074, U_SINGLE: 2.0**-149}

Node = tuple[np.ndarray, np.ndarray, np.ndarray]  # (lo, hi, err), arrays over the boxes


def _gamma(k: int, u: float) -> float:
    return k * u / (1.0 - k * u) * _ERR_UP if k > 0 else 0.0


def _mag(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.maximum(np.abs(lo), np.abs(hi))


def _mig(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.where((lo <= 0) & (hi >= 0), 0.0, np.minimum(np.abs(lo), np.abs(hi)))


def _widen(lo: np.ndarray, hi: np.ndarray, r: float = _R_ARITH) -> tuple[np.ndarray, np.ndarray]:
    return lo - (np.abs(lo) * r + _TINY), hi + (np.abs(hi) * r + _TINY)


def _up(err: np.ndarray) -> np.ndarray:
    e = np.asarray(err, dtype=np.float64) * _ERR_UP
    return np.where(np.isnan(e), np.inf, e)


def literal(c: sp.Expr, u: float) -> tuple[float, float, float]:
    """(lo, hi, err) of a literal: an enclosure of its exact value and the error of its rounding to
    the precision of ``u`` (the printers round every folded literal once, :mod:`.printing`)."""
    exact = sp.N(c, 40)
    x = float(exact)
    r = float(np.float32(x)) if u == U_SINGLE else x
    err = abs(float(sp.N(c - sp.Rational(r), 30))) * _ERR_UP
    lo, hi = _widen(np.float64(x), np.float64(x))
    return float(lo), float(hi), err


class _Interval(Interpreter[Node]):
    """(lo, hi, err) of each node over boxes, in unit roundoff ``u``; one rule per IR operator."""

    NAME = "interval error bound"
    FOLD_NUMBERS = True  # a numeric factor is one literal, rounded once, as the printers write it

    def __init__(self, u: float, math: str = "libm") -> None:
        super().__init__()
        self.u = u
        self.math = math
        self.eta = ETA[u]
        self.floors: dict[sp.Expr, float] = {}

    def op_Number(self, e: sp.Expr) -> Node:
        lo, hi, err = literal(e, self.u)
        return (np.asarray(lo), np.asarray(hi), np.asarray(err))

    def op_Add(self, e: sp.Add) -> Node:
        return self._add([self(a) for a in e.args])

    def op_Mul(self, e: sp.Mul) -> Node:
        return self._mul(e)

    def op_Pow(self, e: sp.Pow) -> Node:
        return self._pow(e)

    def op_Abs(self, e: sp.Abs) -> Node:
        lo, hi, err = self(e.args[0])
        return (_mig(lo, hi), _mag(lo, hi), err)

    def op_sign(self, e: sp.sign) -> Node:
        return self._sign(self(e.args[0]))

    def op_floor(self, e: sp.floor) -> Node:
        # exact in floating point; computed and exact arguments differ by at most err, so their floors
        # by at most the integers in a half-open interval of that length
        lo, hi, err = self(e.args[0])
        return (np.floor(lo), np.floor(hi), np.ceil(err))

    def op_Min(self, e: sp.Expr) -> Node:  # and Max
        parts = [self(a) for a in e.args]
        r = parts[0]
        for p in parts[1:]:
            r = self._minmax(r, p, isinstance(e, sp.Min))
        return r

    op_Max = op_Min

    def op_exp(self, e: sp.Expr) -> Node:  # and the other library calls, by name
        return self._libm(type(e).__name__, self(e.args[0]))

    op_log = op_sin = op_cos = op_tan = op_atan = op_tanh = op_exp

    def floor_of(self, e: sp.Expr) -> float:
        """A lower bound of the *computed* value of ``e`` from its structure alone (-inf if none is
        known): even powers, |x| and exp are >= 0 in floating point too, and rounding is monotone, so a
        sum or product of such terms stays >= the rounded sum or product of their floors (a computed
        1 + sum of squares is >= 1, however wrong the squares)."""
        if e in self.floors:
            return self.floors[e]
        f = -math.inf
        if e.is_Symbol:
            f = self.floor_of(self.defs[e]) if e in self.defs else -math.inf
        elif e.is_number:
            f = max(float(literal(e, self.u)[0]) * (1 - self.u), 0.0) if e > 0 else -math.inf
        elif (e.is_Pow and e.exp.is_Integer and int(e.exp) > 0 and int(e.exp) % 2 == 0) or isinstance(
                e, (sp.Abs, sp.exp)):
            f = 0.0
        elif e.is_Add or e.is_Mul:
            parts = [self.floor_of(a) for a in e.args]
            if min(parts) >= 0:
                total = sum(parts) if e.is_Add else math.prod(parts)
                f = total * (1 - _gamma(len(parts) - 1, self.u))
        self.floors[e] = f
        return f

    def _hull_lo(self, e: sp.Expr, lo: np.ndarray, err: np.ndarray) -> np.ndarray:
        """Lower end of the hull of ``e`` (its exact and computed values), raised to its floor."""
        return np.minimum(lo, np.maximum(lo - err, self.floor_of(e)))

    def _add(self, terms: list[Node]) -> Node:
        lo = sum(t[0] for t in terms)
        hi = sum(t[1] for t in terms)
        mag = sum(_mag(t[0], t[1]) for t in terms)
        prop = sum(t[2] for t in terms)
        computed = mag + prop  # bounds sum |computed term|
        r = len(terms) * _R_ARITH * mag + _TINY
        lo, hi = lo - r, hi + r
        # sums of floats that underflow are exact: no subnormal term
        return lo, hi, _up(prop + _gamma(len(terms) - 1, self.u) * computed)

    def _mul(self, e: sp.Mul) -> Node:
        numeric = sp.Mul(*[a for a in e.args if a.is_number])
        factors = [self(a) for a in e.args if not a.is_number]
        if abs(numeric) != 1:
            lo, hi, err = literal(abs(numeric), self.u)
            factors.append((np.asarray(lo), np.asarray(hi), np.asarray(err)))
        lo, hi = factors[0][0], factors[0][1]
        for flo, fhi, _ in factors[1:]:
            cands = [lo * flo, lo * fhi, hi * flo, hi * fhi]
            lo, hi = np.minimum.reduce(cands), np.maximum.reduce(cands)
            lo, hi = _widen(lo, hi)
        if numeric < 0:
            lo, hi = -hi, -lo
        mags = [_mag(f[0], f[1]) for f in factors]
        errs = [f[2] for f in factors]
        # prod(M + E) - prod(M) as a sum of non-negative terms (no cancellation)
        prop = 0.0
        for k in range(len(factors)):
            term = errs[k]
            for j in range(len(factors)):
                if j != k:
                    term = term * (mags[j] + errs[j] if j < k else mags[j])
            prop = prop + term
        computed = 1.0
        big = 1.0
        for m, er in zip(mags, errs, strict=True):
            computed = computed * (m + er)
            big = big * np.maximum(1.0, m + er)
        n_round = len(factors) - 1
        rounding = _gamma(n_round, self.u) * computed + n_round * self.eta * big * (1 + _gamma(n_round, self.u))
        return lo, hi, _up(prop + rounding)

    def _pow(self, e: sp.Pow) -> Node:
        lo, hi, err = self(e.base)
        x = e.exp
        if x == sp.Rational(1, 2):
            hlo = self._hull_lo(e.base, lo, err)
            slo, shi = _widen(np.sqrt(np.maximum(lo, 0.0)), np.sqrt(np.maximum(hi, 0.0)))
            with np.errstate(divide="ignore", invalid="ignore"):
                prop = np.where(hlo > 0, err / (2 * np.sqrt(np.where(hlo > 0, hlo, 1.0))), np.sqrt(err))
            prop = np.where(hlo >= 0, prop, np.inf)  # a negative computed radicand: NaN in the C
            return slo, shi, _up(prop + self.u * np.sqrt(np.maximum(hi + err, 0.0)) + self.eta)
        if not x.is_Integer or int(x) == 0:
            raise NotImplementedError(f"error bound of {e}")
        n = int(x)
        m = abs(n)
        M, mig = _mag(lo, hi), _mig(lo, hi)
        if m % 2 == 0:
            plo, phi = mig**m, M**m
        else:
            plo, phi = lo**m, hi**m
        plo, phi = _widen(plo, phi, m * _R_ARITH)
        if n > 0:
            # (M + E)^m - M^m = E * sum_k (M + E)^k M^(m-1-k)
            prop = err * sum((M + err) ** k * M ** (m - 1 - k) for k in range(m))
            computed = (M + err) ** m
            rounding = _gamma(m - 1, self.u) * computed + (m - 1) * self.eta * np.maximum(1.0, M + err) ** m * 2
            return plo, phi, _up(prop + rounding)
        hull_mig = _mig(self._hull_lo(e.base, lo, err), hi + err)
        with np.errstate(divide="ignore", invalid="ignore"):
            rlo, rhi = _widen(np.minimum(1.0 / plo, 1.0 / phi), np.maximum(1.0 / plo, 1.0 / phi))
            prop = m * err / hull_mig ** (m + 1)
            computed = 1.0 / hull_mig**m
        rounding = _gamma(m, self.u) * computed + m * self.eta * np.maximum(1.0, computed) * 2
        bad = hull_mig <= 0  # the computed denominator may be 0
        return (np.where(bad, -np.inf, rlo), np.where(bad, np.inf, rhi),
                _up(np.where(bad, np.inf, prop + rounding)))

    def _sign(self, a: Node) -> Node:
        lo, hi, err = a
        # the signs differ only where |exact argument| <= err: nowhere if err = 0 (an exact input)
        certain = (lo - err > 0) | (hi + err < 0) | (err == 0)
        return np.sign(lo), np.sign(hi), np.where(certain, 0.0, 2.0)

    @staticmethod
    def _minmax(a: Node, b: Node, is_min: bool) -> Node:
        f = np.minimum if is_min else np.maximum
        lo, hi = f(a[0], b[0]), f(a[1], b[1])
        a_below = a[1] + a[2] < b[0] - b[2]  # the hulls are disjoint: the same operand wins in both
        b_below = b[1] + b[2] < a[0] - a[2]
        if is_min:
            err = np.where(a_below, a[2], np.where(b_below, b[2], np.maximum(a[2], b[2])))
        else:
            err = np.where(a_below, b[2], np.where(b_below, a[2], np.maximum(a[2], b[2])))
        return lo, hi, err

    def _libm(self, name: str, a: Node) -> Node:
        lo, hi, err = a
        hlo, hhi = lo - err, hi + err
        lib = library_u(name, self.u, self.math)
        with np.errstate(over="ignore", invalid="ignore"):
            if name == "exp":
                vlo, vhi = np.exp(lo), np.exp(hi)
                top = np.exp(hhi)
                prop, size = top * err, top
            elif name == "tan":
                hmag = _mag(hlo, hhi)
                ok = hmag < 1.5707963  # below pi/2 (and below float's pi/2) with margin
                vlo, vhi = np.tan(np.where(ok, lo, 0.0)), np.tan(np.where(ok, hi, 0.0))
                t = np.abs(np.tan(np.where(ok, hmag, 0.0)))
                prop = np.where(ok, (1 + t * t) * err, np.inf)
                size = np.where(ok, t, np.inf)
                vlo, vhi = np.where(ok, vlo, -np.inf), np.where(ok, vhi, np.inf)
            elif name == "atan":
                vlo, vhi = np.arctan(lo), np.arctan(hi)
                m = _mig(hlo, hhi)
                prop, size = err / (1 + m * m), np.abs(np.arctan(_mag(hlo, hhi)))
            elif name == "tanh":
                vlo, vhi = np.tanh(lo), np.tanh(hi)
                t = np.tanh(_mig(hlo, hhi))
                prop, size = (1 - t * t) * err, np.abs(np.tanh(_mag(hlo, hhi)))
            elif name == "log":
                ok = hlo > 0  # else the computed argument may be <= 0: log is -inf or NaN
                vlo = np.where(ok, np.log(np.where(ok, lo, 1.0)), -np.inf)
                vhi = np.where(hi > 0, np.log(np.where(hi > 0, hi, 1.0)), -np.inf)
                prop = np.where(ok, err / np.where(ok, hlo, 1.0), np.inf)
                size = np.where(ok, np.maximum(np.abs(np.log(np.where(ok, hlo, 1.0))), np.abs(np.log(
                    np.where(ok, hhi, 1.0)))), np.inf)
            elif name in ("sin", "cos"):
                # |f'| <= 1: the mean value form around the midpoint, within [-1, 1]
                f = np.sin if name == "sin" else np.cos
                # the radius also covers the roundings of the midpoint and of (hi - lo) / 2
                mid, rad = f((lo + hi) / 2), (hi - lo) / 2 + 2.0**-51 * _mag(lo, hi) + _TINY
                vlo, vhi = np.maximum(mid - rad, -1.0), np.minimum(mid + rad, 1.0)
                prop, size = err, np.minimum(_mag(vlo, vhi) + err, 1.0)
            else:
                raise NotImplementedError(f"error bound of {name}")
        vlo, vhi = _widen(vlo, vhi, _R_LIBM)
        return vlo, vhi, _up(prop + lib * size + self.eta)


def mag(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """max |x| over [lo, hi]."""
    return _mag(lo, hi)


def evaluate(fn: Function, env: Mapping[sp.Symbol, Node], exprs: Sequence[sp.Expr], u: float,
             math: str = "libm") -> list[Node]:
    """(lo, hi, err) of each expression of ``fn`` over boxes; ``env`` gives every input symbol used
    (an intermediate is evaluated when an expression first needs it); ``math``: the library calls'
    allowance (:func:`mrm_codegen.backends.accuracy.library_u`)."""
    ev = _Interval(u, math)
    ev.define(fn)
    for k, v in env.items():
        ev.bind(k, tuple(np.asarray(x, dtype=np.float64) for x in v))  # type: ignore[arg-type]
    with np.errstate(all="ignore"):
        return [ev(sp.sympify(e)) for e in exprs]
