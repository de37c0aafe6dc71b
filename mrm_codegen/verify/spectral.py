"""Certified bounds on the spectral radius of a matrix given as balls (generic: no robot in it).

ρ(A) < r is certified by a Stein certificate: P ≻ 0 with P − (A/r)ᵀP(A/r) ≻ 0, both checked by a Cholesky
factorisation in ball arithmetic (P from SciPy, re-checked exactly; a solver's "success" is not trusted).
ρ(A) > r is certified by the Stein inertia theorem: P − (A/r)ᵀP(A/r) ≻ 0 with vᵀPv < 0 for some v. Neither
certificate → no bound. :func:`simulate_decay_rate` is the float cross-check by power iteration.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from flint import arb, arb_mat

from mrm_codegen.verify.ball import precision, to_arb

#: working precision (bits) of the ball arithmetic of the enclosures and certificates
PREC = 160


def _cholesky_pd(S: arb_mat) -> bool:
    """True only if every symmetric matrix whose lower triangle lies in the balls of S is positive definite."""
    n = S.nrows()
    L = [[arb(0)] * n for _ in range(n)]
    for k in range(n):
        d = S[k, k] - sum((L[k][j] * L[k][j] for j in range(k)), arb(0))
        if not d > 0:
            return False
        L[k][k] = d.sqrt()
        for i in range(k + 1, n):
            L[i][k] = (S[i, k] - sum((L[i][j] * L[k][j] for j in range(k)), arb(0))) / L[k][k]
    return True


def _balance(A: np.ndarray) -> np.ndarray:
    """Power-of-2 diagonal scaling d with D⁻¹AD better conditioned (exact in ball arithmetic)."""
    _, (scale, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    return np.exp2(np.round(np.log2(scale)))


def _scaled(A: list[list[arb]], d: np.ndarray, r: float) -> arb_mat:
    n = len(A)
    return arb_mat([[A[i][j] * to_arb(float(d[j] / d[i])) / to_arb(r) for j in range(n)] for i in range(n)])


def _stein(A: arb_mat, Am: np.ndarray) -> tuple[arb_mat, np.ndarray] | None:
    """P (float, symmetric) with P − AᵀPA ≈ I, and S = P − AᵀPA enclosed."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # ill-conditioning shows up in the exact re-check instead
            P = scipy.linalg.solve_discrete_lyapunov(Am.T, np.eye(Am.shape[0]))
    except (np.linalg.LinAlgError, ValueError):
        return None
    P = (P + P.T) / 2
    if not np.all(np.isfinite(P)):
        return None
    Pb = arb_mat([[to_arb(float(v)) for v in row] for row in P])
    return Pb - A.transpose() * Pb * A, P


def _scaled_stein(A: list[list[arb]], r: float) -> tuple[arb_mat, np.ndarray] | None:
    """:func:`_stein` of Ã = D⁻¹AD/r (the balanced, scaled matrix both certificates test); call inside
    ``precision(PREC)``."""
    Am = np.array([[float(v.mid()) for v in row] for row in A])
    d = _balance(Am)
    return _stein(_scaled(A, d, r), Am * (d[None, :] / d[:, None]) / r)


def certify_radius_below(A: list[list[arb]], r: float) -> bool:
    """ρ(A) < r for every matrix in the balls (Stein certificate, checked in ball arithmetic)."""
    with precision(PREC):
        res = _scaled_stein(A, r)
        if res is None:
            return False
        S, P = res
        Pb = arb_mat([[to_arb(float(v)) for v in row] for row in P])
        return _cholesky_pd(Pb) and _cholesky_pd(S)


def certify_radius_above(A: list[list[arb]], r: float) -> bool:
    """ρ(A) > r for every matrix in the balls: P − ÃᵀPÃ ≻ 0 and vᵀPv < 0 (Ã = A/r, Stein inertia)."""
    with precision(PREC):
        res = _scaled_stein(A, r)
        if res is None:
            return False
        S, P = res
        w, V = np.linalg.eigh(P)
        if not w[0] < 0:
            return False
        v = [to_arb(float(x)) for x in V[:, 0]]
        Pb = arb_mat([[to_arb(float(x)) for x in row] for row in P])
        quad = sum((v[i] * Pb[i, j] * v[j] for i in range(len(v)) for j in range(len(v))), arb(0))
        return bool(quad < 0) and _cholesky_pd(S)


@dataclass
class RadiusEnclosure:
    numeric: float
    lower: float | None     #: certified ρ > lower (None: no certificate)
    upper: float | None     #: certified ρ < upper
    below_one: bool
    above_one: bool


def enclose_radius(A: list[list[arb]]) -> RadiusEnclosure:
    Am = np.array([[float(v.mid()) for v in row] for row in A])
    rho = float(np.max(np.abs(np.linalg.eigvals(Am)))) if Am.size else 0.0
    below, above = certify_radius_below(A, 1.0), certify_radius_above(A, 1.0)
    up = lo = None
    for delta in (1e-12, 1e-10, 1e-8, 1e-6, 1e-4, 1e-3, 1e-2, 1e-1):
        r = rho * (1 + delta) + delta
        if certify_radius_below(A, r):
            up = r
            break
    for delta in (1e-12, 1e-10, 1e-8, 1e-6, 1e-4, 1e-3, 1e-2, 1e-1):
        r = rho * (1 - delta) - delta
        if r <= 0:
            break
        if certify_radius_above(A, r):
            lo = r
            break
    return RadiusEnclosure(rho, lo, up, below, above)


def simulate_decay_rate(A: np.ndarray, blocks: list[list[int]], steps: int = 40000, seed: int = 0) -> list[float]:
    """Decay rate per joint of x_{k+1} = A x_k from a random start: exp(mean log growth per step) over the
    second half of ``steps`` (a power iteration: it converges to ρ of the block)."""
    rng = np.random.default_rng(seed)
    rates = []
    for b in blocks:
        Ab = A[np.ix_(b, b)]
        x = rng.normal(size=len(b))
        logs = np.empty(steps)
        for k in range(steps):
            x = Ab @ x
            nrm = float(np.linalg.norm(x))
            if nrm == 0.0 or not math.isfinite(nrm):
                logs[k:] = -math.inf if nrm == 0.0 else math.inf
                break
            logs[k] = math.log(nrm)
            x /= nrm
        half = steps // 2
        rates.append(math.exp(float(np.mean(logs[half:]))))
    return rates
