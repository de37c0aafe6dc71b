"""Certified peak-to-peak (ℓ1) gains of a stable discrete linear system given as balls (generic: no robot in it).

For x_{k+1} = A x_k + B w_k and the output y_k = c x_{k+1} (a row of the next state, so its direct term is
c B), the impulse response to input j is h_k = c A^k B e_j, k ≥ 0, and for every input sequence with
w_{k,j} ∈ [−W_j⁻, W_j⁺] from rest, y_k lies in [−Σ_j (W_j⁻ P_j + W_j⁺ N_j), Σ_j (W_j⁺ P_j + W_j⁻ N_j)] with
P_j = Σ_k max(h_k, 0) and N_j = Σ_k max(−h_k, 0) (choose w_{k−i} at the bound whose sign matches h_i): the
bound is attained in the limit by those sign sequences, so it is the exact worst case, not an estimate.
P_j + N_j = Σ_k |h_k| is the ℓ1 norm of the impulse response (the peak-to-peak gain).

How it is certified (every step in python-flint ball arithmetic):

* A is brought near diagonal form by a float basis V taken exactly (:func:`near_diagonal_basis`: eigenvectors,
  scaled Schur vectors for clusters of close eigenvalues), T = V⁻¹AV with V⁻¹ enclosed (``acb_mat.inv``): the
  response is unchanged by the similarity (h_k = (cV) T^k (V⁻¹B)), and in this basis |T| has spectral radius
  < 1 (in the original basis |A| can have spectral radius > 1 although ρ(A) < 1);
* the first K terms are summed from v_k = T^k b̃ iterated as exact points (the midpoints of each product T v,
  whose radii δ_k are summed): the true v_k differs by e_k with |e_k| ≤ Σ_j M^(k−1−j) |δ_j|, so the whole sum
  errs by at most |c̃| (I − M)⁻¹ Σ_j |δ_j| (added to the upper bounds, subtracted from the lower); carrying the
  balls instead would let their radii compound (complex balls are rectangles, which grow under rotation).
  Each h_k is a real number contained in the real part of the complex ball c̃ v_k;
* the tail is bounded entrywise: with M ≥ |T| entrywise (upper bounds), |T^j v| ≤ M^j |v|, so
  Σ_{k≥K} |h_k| ≤ |c̃| (I − M)⁻¹ |v_K| whenever I − M is a nonsingular M-matrix, certified by
  a vector x > 0 with (I − M)x > 0 (a semipositive Z-matrix is a nonsingular M-matrix: ρ(M) < 1 and
  (I − M)⁻¹ ≥ 0). The tail is added to both P_j and N_j.

Without the certificate (V ill-conditioned, ρ too close to 1) the gain is None: not certified.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from flint import acb, acb_mat, arb, arb_mat

from mrm_codegen.verify.ball import precision, to_arb
from mrm_codegen.verify.spectral import PREC, lower_double, upper_double

#: the iteration stops when the certified tail is below this fraction of the partial ℓ1 sum (or at MAX_STEPS)
TAIL_FRACTION = 1e-3
#: steps per chunk between tail checks, and the most steps summed explicitly
CHUNK = 256
MAX_STEPS = 1 << 17


@dataclass
class PeakGain:
    """Certified sums of the positive and negative parts of one output's impulse responses, per input."""

    positive: list[float]    #: P_j upper bounds (rounded up)
    negative: list[float]    #: N_j upper bounds (rounded up)
    steps: int               #: K, the terms summed explicitly
    tail: list[float]        #: the certified tail bound per input (included in P_j and N_j)
    positive_lower: list[float]  #: lower bounds of P_j: the first K terms' (rounded down), no tail
    negative_lower: list[float]

    @property
    def l1(self) -> list[float]:
        """Σ_k |h_k| per input (upper bound)."""
        return [p + m for p, m in zip(self.positive, self.negative, strict=True)]


def _abs_upper(z: acb) -> arb:
    return arb(upper_double(abs(z)))


def _ball_to_float(x: arb) -> float:
    return float(x.mid())


#: eigenvalues closer than this (relative to max(1, |λ|)) form one cluster: a Schur basis instead of eigenvectors
CLUSTER_TOL = 1e-6


def near_diagonal_basis(A: np.ndarray) -> np.ndarray | None:
    """A float basis V in which V⁻¹AV is nearly diagonal: eigenvectors for the isolated eigenvalues, and for a
    cluster of close eigenvalues (a defective one, e.g. the loop's repeated 0 of its pure delays, has nearly
    parallel eigenvectors and an unbounded V⁻¹) the Schur vectors of its invariant subspace, scaled by powers of
    2 so that the cluster's triangular block has small off-diagonal entries. Only the certificate's success
    depends on V (any invertible V gives the same h_k)."""
    n = len(A)
    try:
        lam, V = np.linalg.eig(A)
    except np.linalg.LinAlgError:
        return None
    V = V.astype(complex)
    done: set[int] = set()
    for i in range(n):
        if i in done:
            continue
        c = [j for j in range(n) if j not in done and abs(lam[j] - lam[i]) < CLUSTER_TOL * max(1.0, abs(lam[i]))]
        done.update(c)
        if len(c) == 1:
            continue
        centre = complex(np.mean(lam[c]))
        tol = CLUSTER_TOL * max(1.0, abs(centre))
        try:
            T, Z, sdim = scipy.linalg.schur(A.astype(complex), output="complex",
                                            sort=lambda x, ce=centre, t=tol: abs(x - ce) < t)
        except (np.linalg.LinAlgError, ValueError):
            return None
        if sdim != len(c):
            return None
        block = T[:sdim, :sdim]
        off = max((abs(block[a, b]) for a in range(sdim) for b in range(a + 1, sdim)), default=0.0)
        gap = max(1.0 - abs(centre), 0.0)
        delta = 1.0 if off == 0.0 or gap == 0.0 else min(1.0, 2.0 ** math.floor(math.log2(gap / (4.0 * off))))
        for k, j in enumerate(c):
            V[:, j] = Z[:, k] * delta**k
    if not np.all(np.isfinite(V)):
        return None
    return V


def _nonsingular_m_matrix(Z: arb_mat, Zf: np.ndarray) -> bool:
    """Z (a Z-matrix: off-diagonal entries <= 0, exactly) is a nonsingular M-matrix, so Z^-1 >= 0 and ρ(I - Z) < 1:
    certified by a vector x > 0 with Z x > 0 in ball arithmetic (semipositivity; x from a float solve)."""
    try:
        x = np.linalg.solve(Zf, np.ones(len(Zf)))
    except np.linalg.LinAlgError:
        return False
    if not np.all(np.isfinite(x)) or not np.all(x > 0):
        return False
    xb = arb_mat([[arb(float(v))] for v in x])
    y = Z * xb
    return all(y[i, 0] > 0 for i in range(len(Zf)))


def peak_gains(A: list[list[arb]], B: list[list[arb]], outputs: list[int]) -> list[PeakGain] | None:
    """P_j, N_j of y = z⁺[r] for each row r in ``outputs`` and each column j of B, certified; None when the
    tail certificate fails (see the module docstring)."""
    n, m = len(A), len(B[0])
    Am = np.array([[_ball_to_float(v) for v in row] for row in A])
    V = near_diagonal_basis(Am)
    if V is None:
        return None
    with precision(PREC):
        Vb = acb_mat([[acb(to_arb(float(V[i, j].real)), to_arb(float(V[i, j].imag))) for j in range(n)]
                      for i in range(n)])
        try:
            Vinv = Vb.inv()
        except ZeroDivisionError:
            return None
        Ab = acb_mat([[acb(v) for v in row] for row in A])
        T = Vinv * Ab * Vb
        Bt = Vinv * acb_mat([[acb(v) for v in row] for row in B])
        Ct = acb_mat([[Vb[r, j] for j in range(n)] for r in outputs])
        Mu = [[upper_double(abs(T[i, j])) for j in range(n)] for i in range(n)]
        if not all(math.isfinite(x) for row in Mu for x in row):
            return None
        IM = arb_mat([[arb(float(i == j)) - arb(Mu[i][j]) for j in range(n)] for i in range(n)])
        if not _nonsingular_m_matrix(IM, np.eye(n) - np.array(Mu)):
            return None
        try:
            Ninv = IM.inv()
        except ZeroDivisionError:
            return None
        # (I - M)^-1 >= 0 is certified: its upper ends bound it entrywise (the lower ends may dip below 0 by the
        # balls' radii where the true entry is 0)
        Ninv = arb_mat([[arb(upper_double(Ninv[i, j])) for j in range(n)] for i in range(n)])
        Cabs = arb_mat([[_abs_upper(Ct[r, i]) for i in range(n)] for r in range(len(outputs))])
        tail_map = Cabs * Ninv  # |c̃| (I − M)⁻¹, rows = outputs
        pos = [[arb(0)] * m for _ in outputs]
        neg = [[arb(0)] * m for _ in outputs]
        pos_lo = [[arb(0)] * m for _ in outputs]
        neg_lo = [[arb(0)] * m for _ in outputs]
        v = _midpoints(Bt)
        dsum = [[arb(0)] * m for _ in range(n)]   # Σ_k |δ_k|: the rounding of each step, entrywise
        k = 0
        while True:
            for _ in range(CHUNK):
                H = Ct * v
                for r in range(len(outputs)):
                    for j in range(m):
                        re = H[r, j].real
                        hi, lo = re.upper(), re.lower()
                        if hi > 0:
                            pos[r][j] += hi
                            if lo > 0:
                                pos_lo[r][j] += lo
                        if lo < 0:
                            neg[r][j] -= lo
                            if hi < 0:
                                neg_lo[r][j] -= hi
                w = T * v
                for i in range(n):
                    for j in range(m):
                        dsum[i][j] += w[i, j].real.rad() + w[i, j].imag.rad()
                v = _midpoints(w)
                k += 1
            # the true v_K = T^K b~ differs from the iterated midpoints by at most Σ_j M^(K-1-j) |δ_j| <= N Σ|δ|
            drift = Ninv * arb_mat([[arb(upper_double(dsum[i][j])) for j in range(m)] for i in range(n)])
            vabs = arb_mat([[_abs_upper(v[i, j]) + drift[i, j] for j in range(m)] for i in range(n)])
            tail = tail_map * vabs
            tails = [[upper_double(tail[r, j]) for j in range(m)] for r in range(len(outputs))]
            partial = [sum(float(pos[r][j].upper()) + float(neg[r][j].upper()) for j in range(m))
                       for r in range(len(outputs))]
            done = all(sum(tails[r]) <= TAIL_FRACTION * partial[r] or partial[r] == 0.0 and sum(tails[r]) == 0.0
                       for r in range(len(outputs)))
            if done or k >= MAX_STEPS:
                break
        # Σ_k |c~ e_k| <= |c~| Σ_k Σ_j M^(k-1-j) |δ_j| <= |c~| N Σ_j |δ_j| = tail_map Σ|δ|: the midpoints' total error
        err = tail_map * arb_mat([[arb(upper_double(dsum[i][j])) for j in range(m)] for i in range(n)])
        if not all(math.isfinite(t) for row in tails for t in row):
            return None
        out = []
        for r in range(len(outputs)):
            e = [upper_double(err[r, j]) for j in range(m)]
            P = [upper_double(pos[r][j] + arb(tails[r][j]) + arb(e[j])) for j in range(m)]
            N = [upper_double(neg[r][j] + arb(tails[r][j]) + arb(e[j])) for j in range(m)]
            out.append(PeakGain(P, N, k, tails[r], [max(0.0, lower_double(pos_lo[r][j] - arb(e[j]))) for j in range(m)],
                                [max(0.0, lower_double(neg_lo[r][j] - arb(e[j]))) for j in range(m)]))
        return out


def _midpoints(M: acb_mat) -> acb_mat:
    """The exact midpoints of a ball matrix (radius 0): the iteration carries points, and bounds their error
    separately, so that the balls' radii do not compound (rectangular complex balls grow under rotation)."""
    return acb_mat([[acb(M[i, j].real.mid(), M[i, j].imag.mid()) for j in range(M.ncols())]
                    for i in range(M.nrows())])


def float_impulse_sums(A: np.ndarray, B: np.ndarray, row: int, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """P_j, N_j of the first ``steps`` terms by plain float iteration (a cross-check, not a certificate)."""
    c = np.zeros(A.shape[0])
    c[row] = 1.0
    P, N = np.zeros(B.shape[1]), np.zeros(B.shape[1])
    for _ in range(steps):
        h = c @ B
        P += np.maximum(h, 0.0)
        N += np.maximum(-h, 0.0)
        c = c @ A
    return P, N
