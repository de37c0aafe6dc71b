"""Expression printing shared by the C and NumPy backends: literals, products, integer powers.

- Numeric factors of a product are folded into one literal, computed exactly by SymPy and rounded once
  to the target precision (``2*pi*T`` prints as ``6.283185307179586*T``, or ``6.2831855F*T`` in float).
- Integer powers print as multiplications of a symbol (``(x*x)``), never ``pow``; the scheduler has
  already named every compound base (:mod:`mrm_codegen.backends.schedule`).
- Denominators are grouped: ``a*b/(c*d)``.
"""

from __future__ import annotations

import math
import unicodedata
from collections.abc import Sequence

import numpy as np
import sympy as sp

from mrm_codegen.options import Precision
from mrm_codegen.symbolic.operators import ELEMENTARY


def format_literal(value: sp.Expr | float, precision: Precision) -> str:
    """Round-trip literal of ``value`` rounded once to ``precision``, no suffix."""
    precision = Precision.parse(precision, "precision")
    x = float(sp.N(value, 40)) if isinstance(value, sp.Basic) else float(value)
    if not math.isfinite(x):
        raise ValueError(f"non-finite constant {value}")
    v = np.float64(x) if precision is Precision.DOUBLE else np.float32(x)
    a = abs(float(v))
    if a == 0.0:
        return "0.0"
    if 1e-4 <= a < 1e7:
        s = np.format_float_positional(v, unique=True, trim="0")
    else:
        s = np.format_float_scientific(v, unique=True, trim="0", exp_digits=2)
        s = s.replace(".e", ".0e")
    if "." not in s and "e" not in s:
        s += ".0"
    return s


class ArithmeticMixin:
    """Overrides for SymPy printers (put first in the bases). Subclasses define ``literal``."""

    #: elementary functions a printer maps to its backend's calls (``call``): the IR's
    #: (:data:`~mrm_codegen.symbolic.operators.ELEMENTARY`); a printer may extend it
    ELEMENTARY: tuple[str, ...] = ELEMENTARY
    #: the backend's name in messages
    BACKEND = "this backend"

    def literal(self, value: sp.Expr | float) -> str:  # pragma: no cover - abstract
        raise NotImplementedError

    def call(self, name: str, args: list[sp.Expr]) -> str:  # pragma: no cover - abstract
        """The backend's call of the elementary function ``name`` (an :data:`ELEMENTARY` name)."""
        raise NotImplementedError

    def min_max(self) -> tuple[str, str]:  # pragma: no cover - abstract
        """The backend's two-argument minimum and maximum."""
        raise NotImplementedError

    def _print_Symbol(self, expr: sp.Symbol) -> str:
        return expr.name

    def _print_Function(self, expr: sp.Function) -> str:
        name = type(expr).__name__
        if name in self.ELEMENTARY:
            return self.call(name, list(expr.args))
        raise NotImplementedError(f"no {self.BACKEND} printing for {name}")

    _print_exp = _print_Function
    _print_tan = _print_Function
    _print_atan = _print_Function
    _print_tanh = _print_Function
    _print_sin = _print_Function
    _print_cos = _print_Function
    _print_log = _print_Function

    def _print_floor(self, expr: sp.floor) -> str:
        # the backend's own call (SymPy's C printer writes the double floor in float code, its NumPy
        # printer a bare floor)
        return self.call("floor", list(expr.args))

    def _nested(self, name: str, args: Sequence[sp.Expr]) -> str:
        """Min/Max of several arguments as nested two-argument calls of ``name``."""
        args = list(args)
        if len(args) == 1:
            return self._print(args[0])
        return f"{name}({self._print(args[0])}, {self._nested(name, args[1:])})"

    def _print_Min(self, expr: sp.Min) -> str:
        return self._nested(self.min_max()[0], sp.ordered(expr.args))

    def _print_Max(self, expr: sp.Max) -> str:
        return self._nested(self.min_max()[1], sp.ordered(expr.args))

    def power(self, base: str, n: int) -> str:
        """``base`` (a printed symbol) to a positive integer power, as a product."""
        return "(" + "*".join([base] * n) + ")"

    def _print_Integer(self, expr: sp.Integer) -> str:
        return self.literal(expr)

    def _print_Rational(self, expr: sp.Rational) -> str:
        return self.literal(expr)

    def _print_Float(self, expr: sp.Float) -> str:
        return self.literal(expr)

    def _print_NumberSymbol(self, expr: sp.Expr) -> str:
        return self.literal(expr)

    _print_Pi = _print_NumberSymbol
    _print_Exp1 = _print_NumberSymbol

    def _print_NegativeOne(self, expr: sp.Expr) -> str:
        return self.literal(expr)

    _print_One = _print_NegativeOne
    _print_Zero = _print_NegativeOne
    _print_Half = _print_NegativeOne

    def _factor(self, f: sp.Expr) -> str:
        s = self._print(f)  # type: ignore[attr-defined]
        if f.is_Symbol or isinstance(f, (sp.Function, sp.Pow)) or (f.is_number and not s.startswith("-")):
            return s
        return f"({s})"

    def _print_Mul(self, expr: sp.Mul) -> str:
        numeric = [a for a in expr.args if a.is_number]
        others = [a for a in expr.args if not a.is_number]  # SymPy's canonical (hash-free) order
        c = sp.Mul(*numeric) if numeric else sp.Integer(1)
        sign = ""
        if c.is_negative:
            sign, c = "-", -c
        num: list[sp.Expr] = []
        den: list[sp.Expr] = []
        for f in others:
            if f.is_Pow and f.exp.is_Rational and f.exp.is_negative:
                den.append(sp.Pow(f.base, -f.exp, evaluate=False) if f.exp != -1 else f.base)
            else:
                num.append(f)
        parts = [] if c == 1 and num else [self.literal(c)]
        parts += [self._factor(f) for f in num]
        s = "*".join(parts)
        if den:
            d = [self._factor(f) for f in den]
            s += "/" + (d[0] if len(d) == 1 else "(" + "*".join(d) + ")")
        return sign + s

    def _print_Pow(self, expr: sp.Pow) -> str:
        b, e = expr.base, expr.exp
        if e == sp.Rational(1, 2):
            return self.call("sqrt", [b])
        if e == sp.Rational(-1, 2):
            return f"({self.literal(1)}/{self.call('sqrt', [b])})"
        if e.is_Integer and int(e) != 0:
            n = int(e)
            base = self._print(b) if b.is_Symbol else f"({self._print(b)})"  # type: ignore[attr-defined]
            p = base if abs(n) == 1 else self.power(base, abs(n))
            return p if n > 0 else f"({self.literal(1)}/{p})"
        return self.call("pow", [b, e])


_GREEK = {"α": "alpha", "β": "beta", "γ": "gamma", "δ": "delta", "Δ": "Delta", "ε": "eps", "η": "eta",
          "θ": "theta", "λ": "lambda", "μ": "mu", "ν": "nu", "ξ": "xi", "Ξ": "Xi", "π": "pi", "ρ": "rho",
          "σ": "sigma", "τ": "tau", "φ": "phi", "ψ": "psi", "ω": "omega", "∇": "nabla", "∂": "d", "²": "^2",
          "≈": "~", "→": "->", "←": "<-", "±": "+-", "≤": "<=", "≥": ">=", "−": "-", "·": "*", "×": "x",
          "…": "...", "ᵀ": "^T", "⁻¹": "^-1", "⁺": "+", "‖": "||", "—": "-", "–": "-", "§": "sec. "}


def ascii_text(text: str) -> str:
    """ASCII rendering of a note for C comments (embedded toolchains may reject UTF-8 sources)."""
    out = []
    for ch in text:
        if ch in _GREEK:
            out.append(_GREEK[ch])
            continue
        for d in unicodedata.normalize("NFKD", ch):
            if d == "\u0302":
                out.append("hat")
            elif d == "\u0307":
                out.append("dot")
            elif ord(d) < 128:
                out.append(d)
    return "".join(out).replace("*/", "* /").replace("/*", "/ *")
