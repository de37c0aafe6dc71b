"""The numbers and the proven error bound of the generated ``tan``/``tanf`` kernel (``--math kernels``).

The only tan of the step is (13)'s, whose argument is clamped to |a| <= min(1.5706742564823966,
atan(c_F tau_clamp)) < pi/2 (E9), so the kernel's proven path covers |x| <= fl(pi/2); every other x (NaN,
+-inf, |x| > fl(pi/2)) goes to libm's tan, which keeps libm's allowance there.

The kernel (``backends/c/templates/tan_kernel.c.in``) works on a = |x| and copies the sign back:

- a < TINY: tan(x) = x (relative error <= TINY^2/3 + ..., bounded by :func:`terms` as 0.34 TINY^2);
- a <= fl(pi/4): t = a, tan = S/C;
- fl(pi/4) < a <= fl(pi/2): t = hi + lo = a - pi/2 as an unevaluated sum (P1 = fl(pi/2), so a - P1 is
  exact by Sterbenz; P2, P3 the next two parts of pi/2; lo the rounding error of hi, exact by Fast2Sum),
  tan(a) = -cot(t) = -C/S;

with S = hi + (lo + hi (z PS(z))), C = 1 + z PC(z), z = hi hi (lo = 0 on the tan branch), PS and PC the
Taylor polynomials of (sin t - t)/t^3 and (cos t - 1)/t^2 in z, in Horner form. :func:`terms` follows
docs/accuracy.md ("The tan kernel") term by term in the standard model fl(a op b) = (a op b)(1 + d),
|d| <= u, no underflow (TINY keeps every intermediate normal); mpmath evaluates each term at 60 digits and
rounds the total up.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import mpmath as mp

from mrm_codegen.backends.exp_bound import FORMATS, _round


@dataclass(frozen=True)
class TanParams:
    p: int          # significand bits: u = 2^-p
    n_sin: int      # coefficients of PS: sin t = t + t z (s_1 + z (s_2 + ...)), s_i ~ (-1)^i/(2i+1)!
    n_cos: int      # coefficients of PC: cos t = 1 + z (c_1 + z (c_2 + ...)), c_i ~ (-1)^i/(2i)!
    tiny_log2: int  # a < 2^tiny_log2: tan(x) = x


#: the two kernels: the smallest degrees whose truncation is below 0.05 u (checked by tests/backends/test_tan_kernel.py)
KERNEL = {"double": TanParams(53, 8, 8, -27), "single": TanParams(24, 4, 5, -13)}


def constants(precision: str) -> dict[str, float]:
    """The kernel's numbers for ``precision`` (printed by ``backends/c/tan_kernel.py``)."""
    bits, kp = FORMATS[precision].mant + 1, KERNEL[precision]
    with mp.workprec(300):
        half_pi = mp.pi / 2
        p1 = _round(half_pi, bits)
        p2 = _round(half_pi - p1, bits)
        p3 = _round(half_pi - p1 - p2, bits)
        c = {"P1": p1, "P2": p2, "P3": p3, "PIO4": p1 / 2, "TINY": 2.0 ** kp.tiny_log2}
        c.update({f"S{i}": _round((-1) ** i / mp.factorial(2 * i + 1), bits) for i in range(1, kp.n_sin + 1)})
        c.update({f"C{i}": _round((-1) ** i / mp.factorial(2 * i), bits) for i in range(1, kp.n_cos + 1)})
        return c


def _horner_terms(coef: list[mp.mpf], exact: list[mp.mpf], z: mp.mpf, zerr: mp.mpf, u: mp.mpf,
                  trunc: mp.mpf) -> tuple[mp.mpf, mp.mpf]:
    """(upper bound of |p|, error bound) of the Horner value q_0 of sum coef_i z^i at the computed
    z-hat = z (1 + d), |d| <= zerr, against the exact series whose first terms are ``exact``.

    Horner's rounding by the running recurrence q_i = fl(c_i + fl(z q_(i+1))):
    E_i (1 - u) <= |z| E_(i+1) (1 + u) + u |z| Q_(i+1) + u Q_i with Q_i = sum_(j >= i) |c_j| |z|^(j-i) (tighter
    than gamma_2n sum |c_i| z^i, which charges every rounding at the leading coefficient's size); then the
    coefficients' rounding, the argument's error (sup |p'| |z| zerr) and the series' truncation ``trunc``."""
    zh = z * (1 + zerr)
    q = [sum(abs(c) * zh ** (j - i) for j, c in enumerate(coef) if j >= i) for i in range(len(coef))]
    e = mp.mpf(0)
    for i in range(len(coef) - 2, -1, -1):
        e = (zh * e * (1 + u) + u * zh * q[i + 1] + u * q[i]) / (1 - u)
    coefs = sum(abs(c - x) * zh ** i for i, (c, x) in enumerate(zip(coef, exact, strict=True)))
    deriv = sum(i * abs(x) * zh ** (i - 1) for i, x in enumerate(exact) if i) * z * zerr
    return q[0], e + coefs + deriv + trunc


@cache
def terms(precision: str) -> dict[str, float]:
    """Each term of the derivation for ``precision``; ``total_u`` is the relative bound in units of u."""
    kp = KERNEL[precision]
    c = constants(precision)
    with mp.workdps(60):
        u = mp.mpf(2) ** -kp.p
        half_pi = mp.pi / 2
        p1, p2, p3 = (mp.mpf(c[k]) for k in ("P1", "P2", "P3"))
        eps = abs(half_pi - p1 - p2 - p3)                     # the three parts' representation error
        r_min = abs(p1 - half_pi)                             # the closest a of the format to pi/2 is P1
        r_max = max(mp.mpf(c["PIO4"]), half_pi - mp.mpf(c["PIO4"]))  # |r| over both branches
        # cot branch: d = a - P1 exact (Sterbenz); hi = fl(d - P2); lo = (d - hi) - P2 exact (Fast2Sum: d = 0
        # or |d| >= ulp(a) > |P2|, d a multiple of ulp(a)); lo2 = fl(lo - P3): hi + lo2 = r = a - pi/2 within
        # u (u |hi| + |P3|) + eps, |hi| <= |r| (1 + u) + |P3| + eps: relative to |r| >= r_min
        theta = u * u * (1 + u) + ((u + u * u) * abs(p3) + eps * (1 + u)) / r_min  # relative error of hi + lo2
        ell = (u * (1 + u) + (abs(p3) + eps) / r_min) * (1 + theta)               # |lo2| / |hi + lo2|
        t = r_max * (1 + theta)                               # |t| <= t, t = hi + lo2 (a on the tan branch)
        w = t * t
        zerr = (1 + u) * (1 + ell) ** 2 - 1                   # z = fl(hi hi) against t^2
        # sine: PS(w) = (sin t - t)/(t w); the truncation after n_sin terms <= the first omitted term
        s_exact = [(-1) ** i / mp.factorial(2 * i + 1) for i in range(1, kp.n_sin + 1)]
        s_coef = [mp.mpf(c[f"S{i}"]) for i in range(1, kp.n_sin + 1)]
        s_trunc = w ** kp.n_sin / mp.factorial(2 * kp.n_sin + 3)
        ps_abs, e_ps = _horner_terms(s_coef, s_exact, w, zerr, u, s_trunc)
        # S = fl(hi + fl(lo2 + fl(hi fl(z PS)))): the correction of size t w |PS| and lo2's addition
        d_s = t * w * (((1 + ell) * (1 + zerr) * (1 + u) ** 3 - 1) * (ps_abs + e_ps) + e_ps) + u * ell * t * (1 + u)
        e_s = (1 + u) * (1 + d_s / mp.sin(t)) - 1
        # cosine: PC(w) = (cos t - 1)/w; C = fl(1 + fl(z PC))
        c_exact = [(-1) ** i / mp.factorial(2 * i) for i in range(1, kp.n_cos + 1)]
        c_coef = [mp.mpf(c[f"C{i}"]) for i in range(1, kp.n_cos + 1)]
        c_trunc = w ** kp.n_cos / mp.factorial(2 * kp.n_cos + 2)
        pc_abs, e_pc = _horner_terms(c_coef, c_exact, w, zerr, u, c_trunc)
        d_c = w * (((1 + zerr) * (1 + u) ** 2 - 1) * (pc_abs + e_pc) + e_pc)
        e_c = (1 + u) * (1 + d_c / mp.cos(t)) - 1
        # the reduction's error theta moves cot(r) by <= theta r tan r / sin^2(r (1 - theta)), increasing in r
        # (2r/sin 2r is): at r_max
        e_red = theta * r_max * mp.tan(r_max) / mp.sin(r_max * (1 - theta)) ** 2
        # the quotient rounds once; S/C against sin t/cos t within (1 + e_s)/(1 - e_c)
        rel = (1 + u) * (1 + e_s) / (1 - e_c) * (1 + e_red) - 1
        tiny = mp.mpf(c["TINY"])
        rel_tiny = mp.mpf("0.34") * tiny ** 2                 # (tan a - a)/tan a <= a^2/3 + ... for a < 2^-13
        rel = max(rel, rel_tiny)
        up = lambda v: float(mp.nstr(v / u * (1 + mp.mpf(10) ** -12), 17))  # noqa: E731  (rounded up)
        return {"r_max": float(r_max), "r_min": float(r_min), "reduction_u": up(theta), "sin_u": up(e_s),
                "cos_u": up(e_c), "truncation_u": up(max(t * w * s_trunc / mp.sin(t), w * c_trunc / mp.cos(t))),
                "tiny_u": up(rel_tiny), "total_u": up(rel)}


def bound_u(precision: str) -> float:
    """The kernel's relative error bound in units of u (2^-53 double, 2^-24 float) for |x| <= fl(pi/2)
    (every result is normal or an exact zero there)."""
    return terms(precision)["total_u"]


def domain(precision: str) -> float:
    """The largest |x| of the proven path: fl(pi/2) of ``precision`` (beyond it, libm's tan)."""
    return constants(precision)["P1"]


def manifest_entry(precisions: list[str]) -> dict:
    """The manifest's ``c.math.tan`` record of a ``--math kernels`` library."""
    return {"kernel": "generated inline (docs/accuracy.md, The tan kernel)",
            "relative_error_bound_u": {p: bound_u(p) for p in precisions},
            "domain_abs_max": {p: domain(p) for p in precisions},
            "outside_domain": "libm tan/tanf (NaN, +-inf, |x| > fl(pi/2)), within its 4-ulp allowance"}
