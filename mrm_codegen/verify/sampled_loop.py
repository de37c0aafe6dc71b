"""The condition that decides stability of the discrete controller (I3, docs/conditions.md §6): the spectral
radius of the linearised sampled-data loop at the spec's sampling period T is below 1.

The loop, per joint, at rest (constant reference q_d(0), q̇_d = q̈_d = 0, no gravity):

* the discrete controller step of the IR (:func:`~mrm_codegen.symbolic.controller.build_step`, translated
  by :mod:`~mrm_codegen.backends.casadi`): velocity filter, (24), (13), (32), (36)–(38), (50), (64),
  (71), forward Euler at T;
* a rigid linear joint: (M_ii + I_m γ²) q̈ = γ(u − f_b q̇) with the link inertia M_ii at q_d(0) of the
  plant's arm (docs/plant.md §2) and the true viscous friction, held by a zero-order hold (exact discretisation);
* the measurements: link encoder q, motor encoder θ_M = γ(q ± δ(τ_J)) with the plant's true compliance
  (4), (8), (11), τ_J = M_ii q̈ at the end of the last interval (so τ̂_F feeds back one sample late), and
  τ_m = the held command (14).

The Jacobian A = ∂z⁺/∂z is built by CasADi AD and evaluated by running its instruction tape in ball
arithmetic (every spec float exact), so A is enclosed entry by entry. The NN weights and the sgn
integral Ξ_sgn are held frozen: at the operating point their updates are products of deviations
(ŵ̇_iv ∝ e_iv x̂̇_iv, ψ_c ∝ l̇), so the full Jacobian is block-triangular with identity blocks for them
(neutral adaptation modes), and the relay η sgn(e_iv) has zero derivative.

ρ(A) < r is certified by a Stein certificate: P ≻ 0 with P − (A/r)ᵀP(A/r) ≻ 0, both checked by a
Cholesky factorisation in ball arithmetic (P from SciPy, re-checked exactly; a solver's "success" is
not trusted). ρ(A) > r is certified by the Stein inertia theorem: P − (A/r)ᵀP(A/r) ≻ 0 with vᵀPv < 0
for some v. Neither certificate → UNKNOWN.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import scipy.linalg
import sympy as sp
from flint import arb, arb_mat

from mrm_codegen.backends.casadi import ExprTranslator
from mrm_codegen.plant.transmission import torsion
from mrm_codegen.spec.schema import Spec
from mrm_codegen.verify.ball import Undecided, eval_casadi_tape, precision, to_arb
from mrm_codegen.verify.model import ControllerModel
from mrm_codegen.verify.verdict import Condition, Verdict

LOOP_FIELDS = ("xhat_iv", "xi_lin", "pos_prev", "vel_filt", "l_prev", "ldot_filt")
FROZEN_NOTE = "NN weights w_iv, w_c, w_a, w_p and the sgn integral Xi_sgn held frozen at the operating point"
PREC = 160


def link_inertias(spec: Spec, q: list[float]) -> list[float]:
    """Diagonal M_ii(q) of the plant's vertical-plane serial arm (docs/plant.md §2):
    M_ii = Σ_{k≥i} (I_k + m_k ‖r_ck − r_i‖²), r_i the position of joint i, r_ck the centre of mass of link k."""
    L = spec.plant.links
    n = spec.n
    angles = np.cumsum(q)
    joints = [np.zeros(2)]
    for k in range(n - 1):
        joints.append(joints[-1] + L.length[k] * np.array([math.cos(angles[k]), math.sin(angles[k])]))
    coms = [joints[k] + L.com[k] * np.array([math.cos(angles[k]), math.sin(angles[k])]) for k in range(n)]
    return [sum(L.inertia[k] + L.mass[k] * float(np.sum((coms[k] - joints[i]) ** 2)) for k in range(i, n))
            for i in range(n)]


def operating_configuration(spec: Spec) -> list[float]:
    """q_d(0) of the sine reference (E23): the offsets."""
    return [spec.reference.offset[i] for i in range(spec.n)]


@dataclass
class LoopModel:
    """The closed-loop map z⁺ = F(z) of the linearisation, its operating point and names."""

    T: float
    inertias: list[float]
    names: list[str]
    joint_of: list[int]
    z0: np.ndarray
    F: ca.Function          #: F(z, frozen, params, plant) -> z⁺
    J: ca.Function          #: ∂F/∂z, same inputs (SX, expanded)
    frozen0: np.ndarray
    params: np.ndarray
    plant: np.ndarray
    equilibrium_residual: float = 0.0

    def args(self, T: float | None = None) -> list[np.ndarray]:
        params = self.params
        if T is not None:
            params = params.copy()
            params[0] = T
        return [self.z0, self.frozen0, params, self.plant]

    def jacobian_float(self, T: float | None = None) -> np.ndarray:
        """A in float64 (CasADi's numeric evaluation), optionally at another sampling period."""
        return np.asarray(self.J.call([ca.DM(a) for a in self.args(T)])[0], dtype=float)

    def jacobian_ball(self) -> list[list[arb]]:
        """A enclosed entry by entry: the AD tape run in ball arithmetic on the exact floats."""
        with precision(PREC):
            ins = [[to_arb(float(v)) for v in a] for a in self.args()]
            return eval_casadi_tape(self.J, ins)[0]

    def radius(self, T: float | None = None, joint: int | None = None, skip_unit: bool = False) -> float:
        """ρ of A (float eigenvalues); ``skip_unit`` ignores eigenvalues within 1e-9 of 1 (structural)."""
        A = self.jacobian_float(T)
        if joint is not None:
            b = joint_blocks(self)[joint]
            A = A[np.ix_(b, b)]
        ev = np.linalg.eigvals(A)
        if skip_unit:
            ev = ev[np.abs(ev - 1.0) > 1e-9]
        return float(np.max(np.abs(ev))) if ev.size else 0.0


def build_loop(model: ControllerModel, T: float | None = None, inertias: list[float] | None = None) -> LoopModel:
    spec, st = model.spec, model.structure
    n = spec.n
    T = spec.controller.sample_period if T is None else T
    q0 = operating_configuration(spec)
    inertias = link_inertias(spec, q0) if inertias is None else inertias
    params = np.array(model.params, dtype=float)
    if model.port("params").signals[0].name != "T":
        raise RuntimeError("params[0] is not the sampling period T")
    params[0] = T
    ref0 = np.zeros(3 * n)
    for i in range(n):
        ref0[3 * i] = q0[i]
    meas0 = np.zeros(3 * n)
    for i in range(n):
        meas0[3 * i] = q0[i]
        meas0[3 * i + 1] = spec.model.gear[i] * q0[i]
    x_c0 = np.asarray(model.init_casadi.call([ca.DM(meas0), ca.DM(ref0), ca.DM(params)])[0], dtype=float).ravel()
    state_names = [s.name for s in model.port("state").signals]
    loop_idx = [k for k, nm in enumerate(state_names) if nm.split("_", 1)[1] in LOOP_FIELDS]
    frozen_idx = [k for k in range(len(state_names)) if k not in loop_idx]
    nz = len(loop_idx) + 3 * n
    z = ca.SX.sym("z", nz)
    frozen = ca.SX.sym("frozen", len(frozen_idx))
    p = ca.SX.sym("params", params.size)
    pp = ca.SX.sym("plant", 9 * n)  # per joint: M, I_m, gear, fb, c_F, e_F10, c_W, e_W10, torsion_dir
    x_c = [None] * len(state_names)
    for k, idx in enumerate(loop_idx):
        x_c[idx] = z[k]
    for k, idx in enumerate(frozen_idx):
        x_c[idx] = frozen[k]
    base = len(loop_idx)
    meas, plant_next = [], []
    u_prev = [z[base + 3 * i + 2] for i in range(n)]
    plant_vals = []
    for i in range(n):
        q, qd = z[base + 3 * i], z[base + 3 * i + 1]
        M, Im, gear, fb, cF, eF, cW, eW, tdir = (pp[9 * i + k] for k in range(9))
        m_eff = M + Im * gear**2
        qdd = gear * (u_prev[i] - fb * qd) / m_eff
        tau_J = M * qdd
        meas += [q, gear * (q + tdir * _torsion_casadi(tau_J, gear, cF, eF, cW, eW)), u_prev[i]]
        tc = spec.plant.compliance
        plant_vals += [inertias[i], spec.model.motor_inertia[i], spec.model.gear[i], spec.plant.friction.fb[i],
                       tc.c_F[i], tc.e_F10[i], tc.c_W[i], tc.e_W10[i],
                       1.0 if st.torsion_sign == "motor_minus_link" else -1.0]
    u, x_next, _ = model.step_casadi.call([ca.vertcat(*x_c), ca.vertcat(*meas), ca.DM(ref0), p])
    for i in range(n):
        q, qd = z[base + 3 * i], z[base + 3 * i + 1]
        M, Im, gear, fb = (pp[9 * i + k] for k in range(4))
        m_eff = M + Im * gear**2
        a, c = gear / m_eff, gear * fb / m_eff
        h = p[0]
        if spec.plant.friction.fb[i] > 0:
            decay = ca.exp(-c * h)
            g1 = -ca.expm1(-c * h) / c            # ∫_0^T e^{-cs} ds
            q_next = q + g1 * qd + a * (h - g1) / c * u[i]
            qd_next = decay * qd + a * g1 * u[i]
        else:
            q_next = q + h * qd + a * h**2 / 2 * u[i]
            qd_next = qd + a * h * u[i]
        plant_next += [q_next, qd_next, u[i]]
    z_next = ca.vertcat(*[x_next[idx] for idx in loop_idx], *plant_next)
    F = ca.Function("closed_loop", [z, frozen, p, pp], [z_next], ["z", "frozen", "params", "plant"], ["z_next"])
    J = ca.Function("closed_loop_jac", [z, frozen, p, pp], [ca.jacobian(z_next, z)],
                    ["z", "frozen", "params", "plant"], ["A"]).expand()
    names = [state_names[idx] for idx in loop_idx] + [f"j{i + 1}_{f}" for i in range(n)
                                                      for f in ("plant_q", "plant_qd", "u_held")]
    joint_of = [int(nm.split("_", 1)[0][1:]) - 1 for nm in names]
    z0 = np.concatenate([x_c0[loop_idx], np.array([v for i in range(n) for v in (q0[i], 0.0, 0.0)])])
    lm = LoopModel(T, list(inertias), names, joint_of, z0, F, J, x_c0[frozen_idx], params, np.array(plant_vals))
    lm.equilibrium_residual = float(np.max(np.abs(np.asarray(F.call([ca.DM(a) for a in lm.args()])[0]).ravel()
                                                - z0)))
    return lm


def _torsion_casadi(tau, gear, cF, eF, cW, eW) -> ca.SX:
    """δ(τ_J) of the plant (mrm_codegen.plant.transmission: (4), (8), (11)) translated to CasADi."""
    syms = sp.symbols("tau gear cF eF cW eW", real=True)
    tr = ExprTranslator(dict(zip(syms, (tau, gear, cF, eF, cW, eW), strict=True)))
    return tr(torsion(*syms))


# --------------------------------------------------------------------------------------------------
# certificates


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


def certify_radius_below(A: list[list[arb]], r: float) -> bool:
    """ρ(A) < r for every matrix in the balls (Stein certificate, checked in ball arithmetic)."""
    with precision(PREC):
        Am = np.array([[float(v.mid()) for v in row] for row in A])
        d = _balance(Am)
        At = _scaled(A, d, r)
        res = _stein(At, Am * (d[None, :] / d[:, None]) / r)
        if res is None:
            return False
        S, P = res
        Pb = arb_mat([[to_arb(float(v)) for v in row] for row in P])
        return _cholesky_pd(Pb) and _cholesky_pd(S)


def certify_radius_above(A: list[list[arb]], r: float) -> bool:
    """ρ(A) > r for every matrix in the balls: P − ÃᵀPÃ ≻ 0 and vᵀPv < 0 (Ã = A/r, Stein inertia)."""
    with precision(PREC):
        Am = np.array([[float(v.mid()) for v in row] for row in A])
        d = _balance(Am)
        At = _scaled(A, d, r)
        res = _stein(At, Am * (d[None, :] / d[:, None]) / r)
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


# --------------------------------------------------------------------------------------------------


@dataclass
class LoopAnalysis:
    loop: LoopModel
    A: np.ndarray
    eigenvalues: np.ndarray
    per_joint: list[RadiusEnclosure]
    blocks: list[list[int]]
    decoupled: bool
    T_star: float | None = None
    T_star_note: str = ""
    simulated_rate: list[float] = field(default_factory=list)
    sweep: list[tuple[float, float]] = field(default_factory=list)
    error: str | None = None


def joint_blocks(loop: LoopModel) -> list[list[int]]:
    return [[k for k, j in enumerate(loop.joint_of) if j == i] for i in range(max(loop.joint_of) + 1)]


def largest_stable_period(loop: LoopModel, joint: int, nyquist: float,
                          skip_unit: bool = False) -> tuple[float | None, str]:
    """The sampling period where ρ crosses 1, by bisection on float eigenvalues (not certified).

    The filters' cutoffs must stay below the Nyquist frequency (the loader enforces it), so the search
    stops there."""
    T0 = loop.T

    def f(T: float) -> float:
        return loop.radius(T, joint, skip_unit) - 1.0

    stable0 = f(T0) < 0
    lo, hi = (T0, None) if stable0 else (None, T0)
    T = T0
    for _ in range(60):
        T = T * 1.5 if stable0 else T / 1.5
        if stable0 and T >= nyquist:
            top = nyquist * (1 - 1e-9)
            if f(top) < 0:
                return None, f"rho < 1 for every T up to the filters' Nyquist limit {nyquist:.4g} s (numerical)"
            hi = top
            break
        if f(T) < 0:
            lo = T
            if not stable0:
                break
        else:
            hi = T
            if stable0:
                break
    if lo is None or hi is None:
        return None, "no crossing of rho = 1 found down to T/1e10 (numerical search)"
    for _ in range(60):
        mid = math.sqrt(lo * hi)
        if f(mid) < 0:
            lo = mid
        else:
            hi = mid
        if hi / lo < 1 + 1e-6:
            break
    return lo, "largest T with rho < 1 found by bisection on float eigenvalues (numerical, not certified)"


def independent_linear_loop(model: ControllerModel, loop: LoopModel) -> np.ndarray:
    """The linear loop assembled from separately computed pieces, as a check of :func:`build_loop`:
    the controller step's Jacobians w.r.t. state and measurements (CasADi AD, float), the measurement
    map by SymPy differentiation of the plant's flexspline compliance (8) at τ = 0, and the plant's ZOH
    by the matrix exponential (SciPy). The wave generator's slope at exactly zero torque is excluded, as
    in CasADi's derivative of sgn·(1 − e^{−c|τ|}) (E8: it saturates at 1.4e-9 rad)."""
    spec, n = model.spec, model.spec.n
    cf = model.step_casadi
    state_names = [s.name for s in model.port("state").signals]
    loop_idx = [state_names.index(nm) for nm in loop.names if nm in state_names]
    x_c = np.asarray(model.init_casadi.call([ca.DM(_meas0(spec)), ca.DM(_ref0(spec)),
                                              ca.DM(loop.params)])[0]).ravel()
    ins = [x_c, _meas0(spec), _ref0(spec), loop.params]

    def jac(out: str, inp: str) -> np.ndarray:
        from mrm_codegen.backends.casadi import jacobian_function

        return np.asarray(jacobian_function(cf, out, inp).call([ca.DM(a) for a in ins])[0], dtype=float)

    Sxx, Sxm, Sux, Sum = jac("state_next", "state"), jac("state_next", "meas"), jac("u", "state"), jac("u", "meas")
    tau = sp.Symbol("tau", real=True)
    nl = len(loop_idx)
    N = nl + 3 * n
    # meas = Cz z (z = [loop controller states, (q, qd, u_prev) per joint])
    Cz = np.zeros((3 * n, N))
    Ad, Bd = [], []
    for i in range(n):
        tc = spec.plant.compliance
        gear, Im, fb, M = spec.model.gear[i], spec.model.motor_inertia[i], spec.plant.friction.fb[i], loop.inertias[i]
        from mrm_codegen.symbolic.compliance import flexspline_torsion

        d0 = float(sp.diff(flexspline_torsion(tau, tc.c_F[i], tc.e_F10[i]), tau).subs(tau, 0))
        sign = 1.0 if model.structure.torsion_sign == "motor_minus_link" else -1.0
        m_eff = M + Im * gear**2
        dtau_du, dtau_dqd = M * gear / m_eff, -M * gear * fb / m_eff
        q_k, qd_k, u_k = nl + 3 * i, nl + 3 * i + 1, nl + 3 * i + 2
        Cz[3 * i, q_k] = 1.0
        Cz[3 * i + 1, q_k] = gear
        Cz[3 * i + 1, qd_k] = gear * sign * d0 * dtau_dqd
        Cz[3 * i + 1, u_k] = gear * sign * d0 * dtau_du
        Cz[3 * i + 2, u_k] = 1.0
        Ac = np.array([[0.0, 1.0, 0.0], [0.0, -gear * fb / m_eff, gear / m_eff], [0.0, 0.0, 0.0]])
        E = scipy.linalg.expm(Ac * loop.T)
        Ad.append(E[:2, :2])
        Bd.append(E[:2, 2])
    Ax = np.zeros((len(state_names), N))
    for k, idx in enumerate(loop_idx):
        Ax[idx, k] = 1.0
    U = Sux @ Ax + Sum @ Cz                         # u = U z
    A = np.zeros((N, N))
    A[:nl] = (Sxx @ Ax + Sxm @ Cz)[loop_idx]
    for i in range(n):
        rows = [nl + 3 * i, nl + 3 * i + 1]
        cols = [nl + 3 * i, nl + 3 * i + 1]
        A[np.ix_(rows, cols)] += Ad[i]
        A[rows] += np.outer(Bd[i], U[i])
        A[nl + 3 * i + 2] = U[i]
    return A


def _ref0(spec: Spec) -> np.ndarray:
    r = np.zeros(3 * spec.n)
    r[0::3] = operating_configuration(spec)
    return r


def _meas0(spec: Spec) -> np.ndarray:
    m = np.zeros(3 * spec.n)
    q0 = operating_configuration(spec)
    m[0::3] = q0
    m[1::3] = [spec.model.gear[i] * q0[i] for i in range(spec.n)]
    return m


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


# --------------------------------------------------------------------------------------------------


def loop_conditions(model: ControllerModel) -> tuple[list[Condition], LoopAnalysis | None]:
    """ρ(A) < 1 per joint at the spec's T (required), with T*, the spectrum and the simulation check."""
    spec = model.spec
    try:
        loop = build_loop(model)
        A_ball = loop.jacobian_ball()
    except (Undecided, TypeError, RuntimeError, ValueError) as exc:
        return [_loop_unknown(spec, i, f"linearisation failed: {exc}") for i in range(spec.n)], None
    A = np.array([[float(v.mid()) for v in row] for row in A_ball])
    blocks = joint_blocks(loop)
    coupled = any(not A_ball[r][c].is_zero() for bi, b in enumerate(blocks) for r in b
                  for bj, b2 in enumerate(blocks) if bi != bj for c in b2)
    if coupled:  # certify the whole loop once; per-joint rows report the shared enclosure
        encl = [enclose_radius(A_ball)] * len(blocks)
    else:
        encl = [enclose_radius([[A_ball[r][c] for c in b] for r in b]) for b in blocks]
    nyq = 0.5 / max(spec.controller.velocity_filter_hz, spec.controller.ldot_filter_hz)
    analysis = LoopAnalysis(loop, A, np.linalg.eigvals(A), encl, blocks, not coupled)
    try:
        analysis.simulated_rate = simulate_decay_rate(independent_linear_loop(model, loop), blocks)
    except (np.linalg.LinAlgError, ValueError) as exc:
        analysis.error = f"independent simulation failed: {exc}"
    Ts = np.geomspace(loop.T / 8, min(8 * loop.T, nyq * (1 - 1e-9)), 33)
    analysis.sweep = [(float(T), max(loop.radius(float(T), j) for j in range(len(blocks)))) for T in Ts]
    out = []
    for i, (b, e) in enumerate(zip(blocks, encl, strict=True)):
        ev = np.linalg.eigvals(A[np.ix_(b, b)])
        structural = e.upper is not None and e.lower is not None and e.lower < 1.0 < e.upper
        structural = structural or bool(np.any(np.abs(ev - 1.0) < 1e-9))
        T_star, how = largest_stable_period(loop, i, nyq, skip_unit=structural)
        if e.below_one:
            verdict = Verdict.PROVED
        elif e.above_one:
            verdict = Verdict.DISPROVED
        else:
            verdict = Verdict.UNKNOWN
        order = np.argsort(-np.abs(ev))
        # the slowest mode is the filtered-error pole 1 - alpha_e T of (24), which sets the margin; report
        # the largest other modulus too, the one the RISE / tau_F / filter interaction of I3 moves
        slow = 1.0 - spec.gains.alpha_e[i] * loop.T
        others = [abs(v) for v in ev if abs(v - slow) > 10 * spec.gains.alpha_e[i] * loop.T]
        fast = max(others) if others else float("nan")
        if verdict is Verdict.PROVED:
            remedy = None
        elif structural:
            remedy = ("an eigenvalue at 1 to rounding, which ball arithmetic cannot place on either side: the "
                      "I1 invariant l - e_iv - int B u3 = const is conserved when u3 has zero slope in l at "
                      "rest (zero critic weights, critic_init = 'zero'); a stabilising critic (critic_init = "
                      "'game') moves it inside the unit circle. "
                      + (f"The other modes need T < {T_star:.4g} s." if T_star else how))
        else:
            remedy = (f"T < {T_star:.4g} s ({how})" if T_star else how) + \
                "; or a higher velocity-filter cutoff / lower RISE gains (I3)"
        out.append(Condition(
            id=f"rho[j{i + 1}]", equations=["I3", "(24)", "(13)", "(32)", "(36)-(38)", "(50)", "(64)", "(71)"],
            statement=f"spectral radius of the linearised sampled-data loop at T = {loop.T:g} s is < 1 (the "
                      f"margin is the (24) pole 1 - alpha_e T = {slow:.6g}; largest other mode |lambda| = "
                      f"{fast:.4g}); a smooth linearisation at rest: the Coulomb/Stribeck relay of (32) and the "
                      "true Stribeck slope are not in it (docs/simulation.md: limit cycle at 200 Hz filters)",
            verdict=verdict,
            method="CasADi AD Jacobian of the step IR composed with a rigid linear joint (ZOH), run in ball "
                   "arithmetic; Stein certificates P > 0, P - A'PA > 0 (or the inertia form) checked by "
                   "Cholesky in ball arithmetic",
            margin=1.0 - e.numeric,
            assumptions=[
                "linearisation at rest at q_d(0) with constant reference, no gravity; nonsmooth terms "
                "(Coulomb/Stribeck sgn in (32), the relay eta sgn(e_iv), the wave generator at exactly 0 "
                "torque) have derivative 0 there", FROZEN_NOTE + " (neutral modes of the full Jacobian)",
                f"rigid joint: link inertia M_ii = {loop.inertias[i]:.6g} kg m^2 at q_d(0) (docs/plant.md §2), motor "
                "inertia reflected, true viscous friction; tau_J = M_ii qdd at the end of the last interval "
                "(one-sample-delayed tau_F feedback), motor torque measured = held command",
                "ideal encoders (no quantisation), plant's true compliance (4), (8), (11)",
                "spec floats and CasADi's float constants taken exactly",
                "decoupled joints: the linearised loop is block diagonal (checked exactly)" if not coupled else
                "joints coupled: the whole loop certified once",
            ],
            required=True, joint=i + 1,
            details={
                "T_s": loop.T, "rho_numeric": e.numeric, "largest_other_mode_modulus": fast,
                "rho_certified_lower": e.lower, "rho_certified_upper": e.upper,
                "eigenvalues": [[float(ev[k].real), float(ev[k].imag)] for k in order],
                "states": [loop.names[k] for k in b], "link_inertia": loop.inertias[i],
                "equilibrium_residual": loop.equilibrium_residual,
                "largest_stable_T_s": T_star, "largest_stable_T_note": how,
                "simulated_decay_rate": analysis.simulated_rate[i] if analysis.simulated_rate else None,
                "structural_unit_eigenvalue": structural,
            },
            remedy=remedy,
        ))
    return out, analysis


def _loop_unknown(spec: Spec, i: int, why: str) -> Condition:
    return Condition(id=f"rho[j{i + 1}]", equations=["I3"], statement="spectral radius of the linearised "
                     "sampled-data loop < 1", verdict=Verdict.UNKNOWN, method="linearisation", margin=None,
                     assumptions=[why], required=True, joint=i + 1)
