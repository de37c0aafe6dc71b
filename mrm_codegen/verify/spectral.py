"""Certified bounds on the spectral radius of a matrix given as balls (generic: no robot in it).

The eigenvalues are enclosed in ball arithmetic (:func:`enclose_eigenvalues`): the matrix is split into the
diagonal blocks of its exact zero pattern (strongly connected components: the spectrum of a block-triangular
matrix is the union of its diagonal blocks' spectra), each block balanced by exact powers of 2 and its
eigenvalues enclosed by python-flint's ``acb_mat.eig`` (Rump's method: each ball contains one eigenvalue of every
matrix in the input balls). Everything is software arithmetic at :data:`PREC` bits, so the enclosures, their
midpoints and every number derived from them are the same on every machine (docs/reproducibility.md).

When an eigenvalue cannot be isolated (a multiple eigenvalue in one block), the Stein certificates remain:
ρ(A) < r is certified by a Stein certificate: P ≻ 0 with P − (A/r)ᵀP(A/r) ≻ 0, both checked by a Cholesky
factorisation in ball arithmetic (P from SciPy, re-checked exactly; a solver's "success" is not trusted).
ρ(A) > r is certified by the Stein inertia theorem: P − (A/r)ᵀP(A/r) ≻ 0 with vᵀPv < 0 for some v. Neither
certificate → no bound. :func:`simulate_decay_rate` is the float cross-check by power iteration.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
from flint import acb, acb_mat, arb, arb_mat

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


def diagonal_blocks(depends: list[list[bool]]) -> list[list[int]]:
    """The strongly connected components of the graph i → j (row i depends on column j), each sorted, in the
    order Tarjan's algorithm closes them: the diagonal blocks of a block-triangular permutation."""
    n = len(depends)
    index: dict[int, int] = {}
    low: dict[int, int] = {}
    stack: list[int] = []
    on_stack: set[int] = set()
    out: list[list[int]] = []

    def visit(v: int) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in range(n):
            if w != v and depends[v][w]:
                if w not in index:
                    visit(w)
                    low[v] = min(low[v], low[w])
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            out.append(sorted(comp))

    for v in range(n):
        if v not in index:
            visit(v)
    return out


def _balance_exponents(M: list[list[arb]], sweeps: int = 64) -> list[int]:
    """e_i with D = diag(2^e_i) making D⁻¹MD's row and column sums of |midpoints| comparable (Parlett–Reinsch
    with the scaling rounded to powers of 2, in a fixed order: the same exponents on every machine). Only the
    conditioning of the enclosure depends on it; D⁻¹MD has the eigenvalues of M exactly."""
    n = len(M)
    mags = [[abs(float(M[i][j].mid())) for j in range(n)] for i in range(n)]
    e = [0] * n
    for _ in range(sweeps):
        changed = False
        for i in range(n):
            col = sum(mags[k][i] * 2.0 ** (e[i] - e[k]) for k in range(n) if k != i)
            row = sum(mags[i][k] * 2.0 ** (e[k] - e[i]) for k in range(n) if k != i)
            if col == 0.0 or row == 0.0:
                continue
            step = round(math.log2(row / col) / 2)
            if step:
                e[i] += step
                changed = True
        if not changed:
            break
    return e


def enclose_eigenvalues(A: list[list[arb]]) -> list[acb] | None:
    """Balls containing the eigenvalues of every matrix in the balls of A (with multiplicity), or None when
    some block's eigenvalues cannot be isolated (a multiple eigenvalue). Call inside ``precision(PREC)``."""
    n = len(A)
    out: list[acb] = []
    for block in diagonal_blocks([[not A[i][j].is_zero() for j in range(n)] for i in range(n)]):
        M = [[A[i][j] for j in block] for i in block]
        if len(block) == 1:
            out.append(acb(M[0][0]))
            continue
        e = _balance_exponents(M)
        B = acb_mat([[acb(M[i][j] * arb(2) ** (e[j] - e[i])) for j in range(len(block))]
                     for i in range(len(block))])
        try:
            out += list(B.eig())
        except ValueError:
            return None
    return out


def upper_double(x: arb) -> float:
    """The smallest double ≥ every point of x's ball."""
    f = float(x.upper())
    return math.nextafter(f, math.inf) if not arb(f) >= x.upper() else f


def lower_double(x: arb) -> float:
    """The largest double ≤ every point of x's ball."""
    f = float(x.lower())
    return math.nextafter(f, -math.inf) if not arb(f) <= x.lower() else f


def modulus_order(ev: list[acb]) -> list[acb]:
    """The eigenvalues by decreasing |midpoint|, ties by increasing imaginary part (a total, machine-free order)."""
    return sorted(ev, key=lambda z: (-abs(complex(z.mid())), float(z.imag.mid())))


@dataclass
class RadiusEnclosure:
    numeric: float | None   #: midpoint of the certified enclosure of ρ (None: no enclosure)
    lower: float | None     #: certified ρ ≥ lower (None: no certificate)
    upper: float | None     #: certified ρ ≤ upper
    below_one: bool
    above_one: bool
    eigenvalues: list[acb] = field(default_factory=list)  #: enclosures, :func:`modulus_order`; [] without them
    method: str = "eigenvalue enclosures"

    def mid_eigenvalues(self) -> list[complex]:
        return [complex(z.mid()) for z in self.eigenvalues]


def enclose_radius(A: list[list[arb]], skip: Callable[[acb], bool] | None = None) -> RadiusEnclosure:
    """ρ(A) enclosed from the eigenvalue balls; ``skip`` leaves out the eigenvalues it selects (e.g. a structural
    one at 1). Without enclosures (a multiple eigenvalue), the Stein certificates of ρ < 1 and ρ > 1 alone."""
    with precision(PREC):
        ev = enclose_eigenvalues(A)
        if ev is None:
            below, above = certify_radius_below(A, 1.0), certify_radius_above(A, 1.0)
            return RadiusEnclosure(None, None, None, below, above, method="Stein certificates")
        ev = modulus_order(ev)
        kept = [z for z in ev if skip is None or not skip(z)]
        if not kept:
            return RadiusEnclosure(0.0, 0.0, 0.0, True, False, ev)
        mods = [abs(z) for z in kept]
        top = max(range(len(mods)), key=lambda k: float(mods[k].mid()))
        return RadiusEnclosure(float(mods[top].mid()), max(lower_double(m) for m in mods),
                               max(upper_double(m) for m in mods), all(bool(m < 1) for m in mods),
                               any(bool(m > 1) for m in mods), ev)


#: significant digits the float power iteration's decay rate is reported with: its float noise is ~1e-14
#: relative (the matrix products' rounding), so 9 digits are the same on every machine
DECAY_RATE_DIGITS = 9


def simulate_decay_rate(A: np.ndarray, blocks: list[list[int]], steps: int = 40000, seed: int = 0) -> list[float]:
    """Decay rate per joint of x_{k+1} = A x_k from a random start: exp(mean log growth per step) over the
    second half of ``steps`` (a power iteration: it converges to ρ of the block), rounded to
    :data:`DECAY_RATE_DIGITS` significant digits. The products are elementwise multiplications and row sums in a
    fixed order (no BLAS kernel, whose summation order depends on the CPU)."""
    rng = np.random.default_rng(seed)
    rates = []
    for b in blocks:
        Ab = np.ascontiguousarray(A[np.ix_(b, b)])
        x = rng.normal(size=len(b))
        logs = np.empty(steps)
        for k in range(steps):
            x = (Ab * x[None, :]).sum(axis=1)
            nrm = math.sqrt(float((x * x).sum()))
            if nrm == 0.0 or not math.isfinite(nrm):
                logs[k:] = -math.inf if nrm == 0.0 else math.inf
                break
            logs[k] = math.log(nrm)
            x /= nrm
        half = steps // 2
        rate = math.exp(math.fsum(logs[half:]) / (steps - half))
        rates.append(float(f"{rate:.{DECAY_RATE_DIGITS}g}") if math.isfinite(rate) else rate)
    return rates
