"""Accuracy of generated code: a high-precision oracle, rounding-error bounds, physical input samples.

- :func:`mp_evaluate` evaluates an IR function with mpmath at 50 digits: the math, independent of
  every printer (the oracle the generated C and NumPy are compared with).
- :func:`error_bound` is a first-order running rounding-error analysis of the same expressions in a
  given unit roundoff u (2⁻⁵³ double, 2⁻²⁴ single): each operation contributes its rounding (sums
  γ_{k−1}Σ|xᵢ|, products (k−1)u|v|, libm calls ``LIB_U``·u|v|, representation error of each literal)
  and propagates its operands' bounds through its derivative (|∂f/∂x|·εₓ); sgn jumps (bound 2) only
  where its argument is within its own bound of 0. Tolerances built on it are therefore justified by
  the conditioning of each formula at each sample, not tuned to pass.
- :func:`physical_inputs` maps uniform draws in [0, 1] to physically meaningful inputs of any
  generated function (reference on the spec's trajectory range, encoder readings consistent with a
  bounded torsion, weights in their operating range, the spec's parameters scaled by [1/2, 2]).
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence

import mpmath
import numpy as np
import sympy as sp

from mrm_codegen.spec.schema import Spec
from mrm_codegen.symbolic.ir import Function
from mrm_codegen.symbolic.layout import Structure, param_layout
from mrm_codegen.symbolic.parameters import joint_param_values, param_values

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


# ---------------------------------------------------------------------------------------------
# physical inputs

_JOINT = re.compile(r"^j(\d+)_(.+)$")
_VEC = re.compile(r"^(w_iv|w_c|w_a|w_p|sigma_iv|dsigma_iv|grad_sigma_c|w_c0|id_scale|id_c\d+)_(\d+)$")


def n_draws(fn: Function) -> int:
    """Uniform draws :func:`physical_inputs` consumes per sample (one per input element)."""
    return sum(p.size for p in fn.inputs)


class _Joint:
    """Physical scales of one joint from the spec."""

    def __init__(self, spec: Spec, i: int, w_c0: Sequence[float]) -> None:
        r = spec.reference
        self.p = joint_param_values(spec, i)
        omega = 2 * math.pi / r.period
        self.A = abs(r.amplitude[i]) + 1e-3
        self.off = r.offset[i]
        self.qd = self.A * omega
        self.qdd = self.A * omega**2
        self.v = 2 * self.qd + 0.5  # velocities (rad/s): reference plus tracking transients
        pj = self.p
        self.torsion = 1.5 * math.atan(pj["c_F"] * pj["tau_clamp"]) / (pj["c_F"] * pj["e_F10"])
        self.w_c = 3 * max(max((abs(x) for x in w_c0), default=0.0), 1e-6)


def physical_inputs(fn: Function, spec: Spec, draws: np.ndarray, joint: int = 0,
                    params: Sequence[float] | None = None) -> list[np.ndarray]:
    """Inputs of ``fn`` (arrays (batch, size) per port) from uniform ``draws`` (batch, n_draws(fn)).

    Signals of the step/init are matched by name (``j<i>_<field>``); component signals (no joint
    prefix) use joint ``joint``'s scales and parameters. Each element uses its own draw d ∈ [0, 1]
    (d = 0.5 maps to the centre of its range, e.g. exactly 0 for symmetric ranges). ``params`` is
    ``param_values(spec)`` when the caller has it already (it is slow to recompute).
    """
    d = np.atleast_2d(np.asarray(draws, dtype=np.float64))
    if d.shape[1] != n_draws(fn):
        raise ValueError(f"{fn.name}: {d.shape[1]} draws, expected {n_draws(fn)}")
    pv = list(params) if params is not None else param_values(spec)
    w_c0_of = _w_c0_blocks(spec, pv)
    joints = [_Joint(spec, i, w_c0_of[i]) for i in range(spec.n)]
    cols: dict[str, np.ndarray] = {}
    offsets = {}
    k = 0
    for port in fn.inputs:
        offsets[port.name] = k
        k += port.size

    def sym(lo: float, hi: float, x: np.ndarray) -> np.ndarray:
        return lo + (hi - lo) * x

    def scale(x: np.ndarray) -> np.ndarray:  # parameters: the spec value times 2^[-1, 1]
        return np.exp2(2 * x - 1)

    order = sorted(range(len(fn.inputs)), key=lambda j: ("params", "jparams", "ref", "meas").index(
        fn.inputs[j].name) if fn.inputs[j].name in ("params", "jparams", "ref", "meas") else 9)
    out: list[np.ndarray | None] = [None] * len(fn.inputs)
    for pi in order:
        port = fn.inputs[pi]
        arr = np.empty((d.shape[0], port.size))
        for k, sig in enumerate(port.signals):
            x = d[:, offsets[port.name] + k]
            m = _JOINT.match(sig.name)
            i, field = (int(m.group(1)) - 1, m.group(2)) if m else (joint, sig.name)
            if port.name == "params":
                base = pv[k]
                arr[:, k] = base * scale(x) if base != 0 else 0.0
            elif port.name == "jparams":
                base = spec.controller.sample_period if field == "T" else joints[i].p[field]
                arr[:, k] = base * scale(x)
            else:
                arr[:, k] = _physical(field, joints[i], x, cols, i, spec)
            cols[f"{i}:{field}"] = arr[:, k]
        out[pi] = arr
    return [a for a in out if a is not None]


def _w_c0_blocks(spec: Spec, pv: Sequence[float]) -> list[list[float]]:
    """w_c0 of each joint from the params vector, where the params layout puts it."""
    layout = param_layout(Structure.from_spec(spec))
    return [list(pv[layout.slice("w_c0", i)]) for i in range(spec.n)]


def _physical(field: str, J: _Joint, x: np.ndarray, cols: dict, i: int, spec: Spec) -> np.ndarray:
    m = _VEC.match(field)
    base = m.group(1) if m else field
    s = lambda r: r * (2 * x - 1)  # noqa: E731 - symmetric range [-r, r]
    p = J.p
    if base == "q_d":
        return J.off + s(J.A)
    if base == "qd_d":
        return s(J.qd)
    if base == "qdd_d":
        return s(J.qdd)
    if base == "q_link":
        q_d = cols.get(f"{i}:q_d", J.off)
        return q_d + s(0.05)
    if base == "theta_motor":
        q = cols.get(f"{i}:q_link", J.off)
        sign = 1.0 if spec.interpretation.torsion_sign == "motor_minus_link" else -1.0
        return p["gear"] * (q + sign * s(J.torsion))
    if base == "tau_motor":
        return s(1.2 * p["u_max"])
    if base in ("xhat_iv", "x2", "vel_filt"):
        return s(J.v)
    if base == "pos_prev":
        if spec.interpretation.velocity_source == "link":
            pos = cols.get(f"{i}:q_link", J.off)
        else:
            pos = cols.get(f"{i}:theta_motor", p["gear"] * J.off) / p["gear"]
        return pos - spec.controller.sample_period * s(J.v)
    if base in ("xi_lin", "xhat_dot"):
        return s(100.0)
    if base == "xi_sgn":
        return s(10.0)
    if base == "w_iv":
        return s(0.5 * p["W_bar"])
    if base == "w_c":
        return s(J.w_c)
    if base == "w_a":
        return s(0.5 * p["u_max"])
    if base == "w_p":
        return s(1.0)
    if base in ("l_prev", "l"):
        return s(J.v * 0.3)
    if base in ("ldot_filt", "ldot"):
        return s(5.0)
    if base == "tau_F_hat":
        return s(p["tau_clamp"])
    if base == "sigma_iv":
        return x
    if base == "dsigma_iv":
        return s(3.0)
    if base == "e_iv":
        return s(0.05)
    if base == "u_U":
        return s(p["u_max"])
    if base == "p_U":
        return s(1.0)
    raise KeyError(f"no physical range for signal {field!r}")
