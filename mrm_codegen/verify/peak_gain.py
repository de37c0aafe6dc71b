"""Certified peak-to-peak (ℓ1) gains of a stable discrete linear system given as balls (generic: no robot in it).

For x_{k+1} = A x_k + B w_k and the output y_k = c x_{k+1} (a row of the next state, so its direct term is
c B), the impulse response to input j is h_k = c A^k B e_j, k ≥ 0, and for every input sequence with
w_{k,j} ∈ [−W_j⁻, W_j⁺] from rest, y_k lies in [−Σ_j (W_j⁻ P_j + W_j⁺ N_j), Σ_j (W_j⁺ P_j + W_j⁻ N_j)] with
P_j = Σ_k max(h_k, 0) and N_j = Σ_k max(−h_k, 0) (choose w_{k−i} at the bound whose sign matches h_i): the
bound is attained in the limit by those sign sequences, so it is the exact worst case, not an estimate.
P_j + N_j = Σ_k |h_k| is the ℓ1 norm of the impulse response (the peak-to-peak gain).

How it is certified (every step in python-flint ball arithmetic):

* A is brought near diagonal form by a float eigenvector matrix V taken exactly, T = V⁻¹AV with V⁻¹ enclosed
  (``acb_mat.inv``): the response is unchanged by the similarity (h_k = (cV) T^k (V⁻¹B)), and in this basis
  the ball iteration does not blow up (in the original basis |A| can have spectral radius > 1 although
  ρ(A) < 1, and a ball iteration's radii grow like ρ(|A|)^k);
* the first K terms are summed from v_k = T^k b̃ iterated in balls; each h_k is a real number contained in the
  real part of the complex ball c̃ v_k;
* the tail is bounded entrywise: with M ≥ |T| entrywise (upper bounds), |T^j v| ≤ M^j |v|, so
  Σ_{k≥K} |h_k| ≤ |c̃| (I − M)⁻¹ |v_K| whenever I − M is a nonsingular M-matrix, certified by the enclosure of
  (I − M)⁻¹ being entrywise ≥ 0 (a Z-matrix with a nonnegative inverse has ρ(M) < 1). The tail is added to
  both P_j and N_j.

Without the certificate (V ill-conditioned, ρ too close to 1) the gain is None: not certified.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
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


def peak_gains(A: list[list[arb]], B: list[list[arb]], outputs: list[int]) -> list[PeakGain] | None:
    """P_j, N_j of y = z⁺[r] for each row r in ``outputs`` and each column j of B, certified; None when the
    tail certificate fails (see the module docstring)."""
    n, m = len(A), len(B[0])
    Am = np.array([[_ball_to_float(v) for v in row] for row in A])
    try:
        _, V = np.linalg.eig(Am)
    except np.linalg.LinAlgError:
        return None
    if not np.all(np.isfinite(V)):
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
        try:
            Ninv = IM.inv()
        except ZeroDivisionError:
            return None
        if not all(Ninv[i, j].lower() >= 0 for i in range(n) for j in range(n)):
            return None
        Cabs = arb_mat([[_abs_upper(Ct[r, i]) for i in range(n)] for r in range(len(outputs))])
        tail_map = Cabs * Ninv  # |c̃| (I − M)⁻¹, rows = outputs
        pos = [[arb(0)] * m for _ in outputs]
        neg = [[arb(0)] * m for _ in outputs]
        pos_lo = [[arb(0)] * m for _ in outputs]
        neg_lo = [[arb(0)] * m for _ in outputs]
        v = Bt
        k = 0
        tails: list[list[float]] = []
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
                v = T * v
                k += 1
            vabs = arb_mat([[_abs_upper(v[i, j]) for j in range(m)] for i in range(n)])
            tail = tail_map * vabs
            tails = [[upper_double(tail[r, j]) for j in range(m)] for r in range(len(outputs))]
            partial = [sum(float(pos[r][j].upper()) + float(neg[r][j].upper()) for j in range(m))
                       for r in range(len(outputs))]
            done = all(sum(tails[r]) <= TAIL_FRACTION * partial[r] or partial[r] == 0.0 and sum(tails[r]) == 0.0
                       for r in range(len(outputs)))
            if done or k >= MAX_STEPS:
                break
        if not all(math.isfinite(t) for row in tails for t in row):
            return None
        out = []
        for r in range(len(outputs)):
            P = [upper_double(pos[r][j] + arb(tails[r][j])) for j in range(m)]
            N = [upper_double(neg[r][j] + arb(tails[r][j])) for j in range(m)]
            out.append(PeakGain(P, N, k, tails[r], [lower_double(pos_lo[r][j]) for j in range(m)],
                                [lower_double(neg_lo[r][j]) for j in range(m)]))
        return out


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
