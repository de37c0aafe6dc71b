"""The linearised sampled-data loop of the stability condition (I3, docs/conditions.md §6): the closed-loop
map z⁺ = F(z) of the controller step and a rigid linear joint, its Jacobian A = ∂z⁺/∂z and an independent
assembly of A as a check.

The loop, per joint, at rest (constant reference q_d(0), q̇_d = q̈_d = 0, no gravity):

* the discrete controller step of the IR (:func:`~mrm_codegen.symbolic.controller.build_step`, translated
  by :mod:`~mrm_codegen.backends.casadi`): velocity filter, (24), (13), (32), (36)–(38), (50), (64),
  (71), forward Euler at T;
* a rigid linear joint: (M_ii + I_m γ²) q̈ = γ(u − f_b q̇) with the link inertia M_ii at q_d(0) of the
  plant's arm (docs/plant.md §2; the plant's own mass matrix, :func:`~mrm_codegen.plant.parameters.link_inertias`)
  and the true viscous friction, held by a zero-order hold (exact discretisation);
* the measurements: link encoder q, motor encoder θ_M = γ(q ± δ(τ_J)) with the plant's true compliance
  (4), (8), (11), τ_J = M_ii q̈ at the end of the last interval (so τ̂_F feeds back one sample late), and
  τ_m = the held command (14).

The Jacobian is built by CasADi AD and evaluated by running its instruction tape in ball arithmetic (every
spec float exact), so A is enclosed entry by entry. The NN weights and the sgn integral Ξ_sgn are held
frozen: at the operating point their updates are products of deviations (ŵ̇_iv ∝ e_iv x̂̇_iv, ψ_c ∝ l̇), so
the full Jacobian is block-triangular with identity blocks for them (neutral adaptation modes), and the
relay η sgn(e_iv) has zero derivative.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.linalg
import sympy as sp
from flint import acb, arb

from mrm_codegen.backends.casadi import ExprTranslator, jacobian_function
from mrm_codegen.plant.parameters import link_inertias
from mrm_codegen.plant.transmission import torsion
from mrm_codegen.spec.schema import Spec
from mrm_codegen.symbolic.compliance import flexspline_torsion
from mrm_codegen.verify.ball import eval_casadi_tape, precision, to_arb
from mrm_codegen.verify.model import ControllerModel
from mrm_codegen.verify.spectral import PREC, RadiusEnclosure, enclose_radius

#: controller state fields (per joint) that move at rest; the others (NN weights, Xi_sgn) are held frozen
LOOP_FIELDS = ("xhat_iv", "xi_lin", "pos_prev", "vel_filt", "l_prev", "ldot_filt")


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
    #: ∂F/∂w at w = 0: the encoder readings' perturbation w (link q, motor θ_M per joint) as an input
    Jw: ca.Function | None = None

    def args(self, T: float | None = None) -> list[np.ndarray]:
        params = self.params
        if T is not None:
            params = params.copy()
            params[0] = T
        return [self.z0, self.frozen0, params, self.plant]

    def jacobian_float(self, T: float | None = None) -> np.ndarray:
        """A in float64 (CasADi's numeric evaluation), optionally at another sampling period."""
        return np.asarray(self.J.call([ca.DM(a) for a in self.args(T)])[0], dtype=float)

    def jacobian_ball(self, T: float | None = None) -> list[list[arb]]:
        """A enclosed entry by entry: the AD tape run in ball arithmetic on the exact floats, optionally at another
        sampling period."""
        with precision(PREC):
            ins = [[to_arb(float(v)) for v in a] for a in self.args(T)]
            return eval_casadi_tape(self.J, ins)[0]

    def measurement_jacobian_ball(self, T: float | None = None) -> list[list[arb]]:
        """B = ∂z⁺/∂w at w = 0 enclosed entry by entry (the AD tape in ball arithmetic, as :meth:`jacobian_ball`);
        column 2i is joint i's link-encoder reading, column 2i + 1 its motor-encoder reading."""
        if self.Jw is None:
            raise RuntimeError("the loop was built without the measurement input")
        z0, frozen, params, plant = self.args(T)
        with precision(PREC):
            ins = [[to_arb(float(v)) for v in a] for a in (z0, np.zeros(self.Jw.size1_in(1)), frozen, params, plant)]
            return eval_casadi_tape(self.Jw, ins)[0]

    def measurement_jacobian_float(self, T: float | None = None) -> np.ndarray:
        """B in float64 (CasADi's numeric evaluation)."""
        z0, frozen, params, plant = self.args(T)
        return np.asarray(self.Jw.call([ca.DM(a) for a in (z0, np.zeros(self.Jw.size1_in(1)), frozen, params,
                                                            plant)])[0], dtype=float)

    def enclosure(self, T: float | None = None, joint: int | None = None,
                  skip_unit: bool = False) -> RadiusEnclosure:
        """ρ of A (or of ``joint``'s block) enclosed in ball arithmetic; ``skip_unit`` leaves out eigenvalues within
        1e-9 of 1 (the structural one, docs/conditions.md §6)."""
        A = self.jacobian_ball(T)
        if joint is not None:
            b = joint_blocks(self)[joint]
            A = [[A[r][c] for c in b] for r in b]
        return enclose_radius(A, near_unit if skip_unit else None)

    def radius(self, T: float | None = None, joint: int | None = None, skip_unit: bool = False) -> float:
        """ρ of A: the midpoint of its certified enclosure (NaN when the eigenvalues cannot be enclosed)."""
        e = self.enclosure(T, joint, skip_unit)
        return e.numeric if e.numeric is not None else math.nan


def near_unit(z: acb) -> bool:
    """The eigenvalue's midpoint lies within 1e-9 of 1 (the structural unit eigenvalue of the I1 invariant)."""
    return abs(complex(z.mid()) - 1.0) < 1e-9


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
    plant_vals = []
    for i in range(n):
        tc = spec.plant.compliance
        plant_vals += [inertias[i], spec.model.motor_inertia[i], spec.model.gear[i], spec.plant.friction.fb[i],
                       tc.c_F[i], tc.e_F10[i], tc.c_W[i], tc.e_W10[i],
                       1.0 if st.torsion_sign == "motor_minus_link" else -1.0]

    def closed_loop(w: ca.SX | None) -> ca.SX:
        """z⁺ of the loop; ``w`` (2n: link q, motor θ_M per joint) is added to the encoder readings (their
        quantisation errors, docs/conditions.md §8), None for ideal encoders."""
        meas, plant_next = [], []
        u_prev = [z[base + 3 * i + 2] for i in range(n)]
        for i in range(n):
            q, qd = z[base + 3 * i], z[base + 3 * i + 1]
            M, Im, gear, fb, cF, eF, cW, eW, tdir = (pp[9 * i + k] for k in range(9))
            m_eff = M + Im * gear**2
            qdd = gear * (u_prev[i] - fb * qd) / m_eff
            tau_J = M * qdd
            q_meas = q if w is None else q + w[2 * i]
            theta = gear * (q + tdir * _torsion_casadi(tau_J, gear, cF, eF, cW, eW))
            meas += [q_meas, theta if w is None else theta + w[2 * i + 1], u_prev[i]]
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
        return ca.vertcat(*[x_next[idx] for idx in loop_idx], *plant_next)

    z_next = closed_loop(None)
    w = ca.SX.sym("w", 2 * n)
    z_next_w = closed_loop(w)
    F = ca.Function("closed_loop", [z, frozen, p, pp], [z_next], ["z", "frozen", "params", "plant"], ["z_next"])
    J = ca.Function("closed_loop_jac", [z, frozen, p, pp], [ca.jacobian(z_next, z)],
                    ["z", "frozen", "params", "plant"], ["A"]).expand()
    Jw = ca.Function("closed_loop_jac_meas", [z, w, frozen, p, pp], [ca.jacobian(z_next_w, w)],
                     ["z", "w", "frozen", "params", "plant"], ["B"]).expand()
    names = [state_names[idx] for idx in loop_idx] + [f"j{i + 1}_{f}" for i in range(n)
                                                      for f in ("plant_q", "plant_qd", "u_held")]
    joint_of = [int(nm.split("_", 1)[0][1:]) - 1 for nm in names]
    z0 = np.concatenate([x_c0[loop_idx], np.array([v for i in range(n) for v in (q0[i], 0.0, 0.0)])])
    lm = LoopModel(T, list(inertias), names, joint_of, z0, F, J, x_c0[frozen_idx], params, np.array(plant_vals),
                   Jw=Jw)
    lm.equilibrium_residual = float(np.max(np.abs(np.asarray(F.call([ca.DM(a) for a in lm.args()])[0]).ravel()
                                                - z0)))
    return lm


def _torsion_casadi(tau, gear, cF, eF, cW, eW) -> ca.SX:
    """δ(τ_J) of the plant (mrm_codegen.plant.transmission: (4), (8), (11)) translated to CasADi."""
    syms = sp.symbols("tau gear cF eF cW eW", real=True)
    tr = ExprTranslator(dict(zip(syms, (tau, gear, cF, eF, cW, eW), strict=True)))
    return tr(torsion(*syms))


def joint_blocks(loop: LoopModel) -> list[list[int]]:
    return [[k for k, j in enumerate(loop.joint_of) if j == i] for i in range(max(loop.joint_of) + 1)]


def largest_stable_period(loop: LoopModel, joint: int, nyquist: float,
                          skip_unit: bool = False) -> tuple[float | None, str]:
    """The sampling period where ρ crosses 1: a bracket [T_lo, T_hi] with ρ(T_lo) < 1 and ρ(T_hi) > 1 both proved
    in ball arithmetic, narrowed by bisection to 1e-6 relative; returns T_lo. Where neither side can be proved
    (ρ within its enclosure's width of 1) the bisection stops and says so.

    The filters' cutoffs must stay below the Nyquist frequency (the loader enforces it), so the search
    stops there."""
    T0 = loop.T

    def side(T: float) -> int:
        """+1: ρ(T) < 1 proved; −1: ρ(T) > 1 proved; 0: undecided."""
        e = loop.enclosure(T, joint, skip_unit)
        return 1 if e.below_one else -1 if e.above_one else 0

    s0 = side(T0)
    if s0 == 0:
        return None, "rho at the spec's T is within its enclosure of 1: no certified side to start from"
    stable0 = s0 > 0
    lo, hi = (T0, None) if stable0 else (None, T0)
    T = T0
    for _ in range(60):
        T = T * 1.5 if stable0 else T / 1.5
        if stable0 and T >= nyquist:
            top = nyquist * (1 - 1e-9)
            s_top = side(top)
            if s_top > 0:
                return None, f"rho < 1 proved for every T tried up to the filters' Nyquist limit {nyquist:.4g} s"
            if s_top == 0:
                return None, f"rho undecided at the filters' Nyquist limit {nyquist:.4g} s"
            hi = top
            break
        s = side(T)
        if s == 0:
            return None, f"rho within its enclosure of 1 at T = {T:.6g} s: the crossing is not bracketed"
        if s > 0:
            lo = T
            if not stable0:
                break
        else:
            hi = T
            if stable0:
                break
    if lo is None or hi is None:
        return None, "no crossing of rho = 1 found down to T/1e10"
    for _ in range(60):
        if hi / lo < 1 + 1e-6:
            break
        mid = math.sqrt(lo * hi)
        s = side(mid)
        if s > 0:
            lo = mid
        elif s < 0:
            hi = mid
        else:
            break
    return lo, (f"largest T with rho < 1: rho < 1 proved at T = {lo:.7g} s and rho > 1 proved at T = {hi:.7g} s "
                "(ball-arithmetic eigenvalue enclosures, bisection)")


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
