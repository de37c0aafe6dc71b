"""The motor side on the spatial arm (docs/plant.md §2): rotors as bodies on the preceding link.

Three checks of plant/dynamics.py (P0 and P1):

1. a random non-planar 4-joint arm with misaligned rotors, unforced and frictionless, conserves its total energy
   (links + rotors ½ I_m s² + gravity + spring) under RK4 at the integrator's order;
2. on the shipped (planar) specs the plant equals the planar plant used before issue 12 (Lagrange with trigsimp,
   tests/planar_lagrange.py, and (17)'s transpose as the rotor reaction);
3. the rotor terms against Lagrange's equations of the rotor kinetic energy ½ I_m (ω_m + z_m·ω_{i−1})², derived in
   SymPy for a random non-planar 3-joint arm, with Pinocchio's M and bias for the links.

Tolerance of 2 and 3: |ours − ref|_max ≤ 1e-12 · max(|ref|_max, 1). Both sides compute the same float64
quantities by different operation orders (a few hundred roundings of 2.2e-16 relative to the size of the terms,
and q̈ cond(A) ≤ 1e3 more); the floor 1 (rad/s², Nm) keeps the bound meaningful where a value vanishes and is far
below anything physical. A wrong rotor term (the gyroscopic moment dropped, κ transposed) shows at 1e-4 or more.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pinocchio as pin
import planar_lagrange as lagrange
import pytest
import sympy as sp
from plant_cases import frictionless
from spatial_cases import pin_model, random_rows
from tests_paths import SPECS

from mrm_codegen.backends.casadi import batched
from mrm_codegen.backends.pyfunc import compile_python
from mrm_codegen.plant import PlantStructure, build_energy, build_gravity, build_outputs, build_rk4
from mrm_codegen.plant.layout import PLANT_JOINT_PARAMS, plant_param_layout
from mrm_codegen.plant.parameters import link_rows, mass_matrix, plant_param_values
from mrm_codegen.spec import load_spec
from mrm_codegen.spec.arm import ArmGeometry, LinkFrame, misaligned
from mrm_codegen.symbolic.joint_model import interconnection_torque

REL = 1e-12
GEAR, IM = 100.0, 1.2e-5  # Table 1's γ and I_m (specs/reference.toml)


def no_pulse(n: int) -> np.ndarray:
    """The pulse port with zero amplitudes (t0, duration, then 2n amplitudes)."""
    return np.array([0.0, 1.0] + [0.0] * 2 * n)


def _close(ours: np.ndarray, ref: np.ndarray, what: str) -> None:
    err, scale = np.abs(np.asarray(ours) - ref).max(), max(np.abs(ref).max(), 1.0)
    assert err <= REL * scale, f"{what}: |ours - ref| = {err:.3e} > {REL:g} * {scale:.3e}"


def _t(v) -> tuple:
    return tuple(tuple(float(x) for x in r) for r in np.asarray(v)) if np.ndim(v) == 2 else tuple(map(float, v))


def random_arm(n: int, seed: int, tilt: float = 0.3) -> tuple[list[dict], list[float], list[tuple]]:
    """Random rows (spatial_cases.random_rows) and rotor axes: joint i's axis in frame i − 1 (R⁰_i a_i) tilted by
    ``tilt`` rad, much more than the shipped 0.01 rad, so that the coupling and gyroscopic terms are large."""
    rows, gravity = random_rows(n, seed)
    motor = [misaligned(np.asarray(r["rotation"]) @ np.asarray(r["axis"]), tilt) for r in rows]
    return rows, gravity, motor


def arm_params(rows: list[dict], gravity, motor, stiffness: bool = True) -> np.ndarray:
    """The plant params of an arm with Table 1's motor side on every joint, no friction, no damping."""
    geometry = ArmGeometry(tuple(LinkFrame(_t(r["rotation"]), _t(r["translation"]), _t(r["axis"]), float(r["mass"]),
                                           _t(r["com"]), _t(r["inertia"]), tuple(map(float, m)))
                                 for r, m in zip(rows, motor, strict=True)), _t(gravity), "test")
    spec = load_spec(SPECS / "reference.toml")
    c = spec.plant.compliance
    motor_side = {name: 0.0 for name, _, _ in PLANT_JOINT_PARAMS} | {
        "gear": GEAR, "motor_inertia": IM, "v_s": 5e-3, "c_F": c.c_F[0], "e_F10": c.e_F10[0], "c_W": c.c_W[0],
        "e_W10": c.e_W10[0], "link_lsb": 1e-5, "motor_lsb": 1e-3, "torsion_dir": 1.0}
    return np.array(plant_param_layout(len(rows)).vector(
        {"g_x": gravity[0], "g_y": gravity[1], "g_z": gravity[2]}, [motor_side | r for r in link_rows(geometry)]))


def _state(level: str, q, qd, om=None, tJ=None) -> np.ndarray:
    cols = [q, qd] if level == "P0" else [q, qd, om, tJ]
    return np.stack(cols, axis=-1).reshape(*np.shape(q)[:-1], -1)


@pytest.mark.parametrize("level,dt,T", [("P0", 2e-3, 0.5), ("P1", 2e-4, 0.05)])
def test_random_spatial_arm_with_rotors_conserves_energy(level: str, dt: float, T: float) -> None:
    """τ = 0, no friction, no damping, no collision: the RK4 drift of E over T is the integrator's error alone.
    Halving dt must shrink it by ≥ 10 (16 asymptotically; 10 leaves room for the pre-asymptotic range; seen: 16
    for P0, 32 for P1) and at dt/2 it stays ≤ 1e-8·E (seen: 4e-12·E for P0, 3e-9·E for P1, whose steps resolve
    the transmission mode of a few hundred rad/s at ω·dt ≈ 0.05). Dropping the transpose of (17) from the rotor
    reaction does work (seen: 9e-5 J of drift, 6e-6·E) and fails. The gyroscopic moment I_m s (ω × z_m) does no
    work (its power is I_m s (ω × z_m)·ω = 0), so only the Lagrange test below can see it."""
    n = 4
    rows, gravity, motor = random_arm(n, seed=7)
    p = arm_params(rows, gravity, motor)
    ps = PlantStructure(n, level, quantised=False)
    rk4, energy = batched(build_rk4(ps)), batched(build_energy(ps))
    rng = np.random.default_rng(5)
    q, qd = rng.uniform(-np.pi, np.pi, (3, n)), rng.normal(0, 1.5, (3, n))
    x0 = _state(level, q, qd, GEAR * qd + rng.normal(0, 20, (3, n)), rng.normal(0, 2, (3, n)))
    u, pulse = np.zeros((3, n)), np.tile(no_pulse(n), (3, 1))
    E0 = energy(x0, p)[0][:, 0]
    drift = {}
    for h in (dt, dt / 2):
        x = x0.copy()
        for k in range(round(T / h)):
            x = rk4(x, u, np.tile([k * h, h], (3, 1)), pulse, p)[0]
        assert np.abs(x[:, 1] - x0[:, 1]).min() > 1e-2  # the arm really moved
        drift[h] = np.abs(energy(x, p)[0][:, 0] - E0).max()
    scale = np.abs(E0).max()
    assert drift[dt / 2] <= 1e-8 * scale, f"energy drift {drift[dt / 2]:.3e} J > 1e-8 * {scale:.3e} J"
    assert drift[dt] >= 10 * drift[dt / 2], f"drift does not shrink at RK4's order: {drift}"


@functools.cache
def _planar_lagrange(n: int, length: tuple, mass: tuple, com: tuple, inertia: tuple, g_perp: float) -> tuple:
    """M(q), C(q, q̇) q̇ and G(q) of the planar arm by Lagrange (tests/planar_lagrange.py), derived once per
    arm and evaluated in float64 (lambdify; substituting into them took seconds per state)."""
    links = lagrange.LinkSymbols(length, mass, com, inertia, sp.Float(g_perp))
    q, qd = sp.symbols(f"q0:{n}"), sp.symbols(f"qd0:{n}")
    Mq = lagrange.mass_matrix(q, links)
    Cq = sp.Matrix(lagrange.coriolis_vector(q, qd, Mq))
    return (sp.lambdify(q, Mq, "numpy"), sp.lambdify((*q, *qd), Cq, "numpy"),
            sp.lambdify(q, sp.Matrix(lagrange.gravity_vector(q, links)), "numpy"))


def _planar_reference(spec, level: str, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """q̈ and τ_J of the plant before issue 12: M, C q̇, G by Lagrange (planar, angles from the horizontal,
    in-plane gravity g·|z × e_z|), rotor coupling κ_ij = z_mi·z_lj of (17) with the spec's axes, no friction."""
    from mrm_codegen.spec import axes
    from mrm_codegen.spec.arm import misaligned as tilt

    n, L = spec.n, spec.plant.links
    zl = [np.array(axes.unit_axis(z)) for z in spec.robot.z_link]
    zm = [np.array(tilt(axes.unit_axis(z), L.misalignment)) for z in spec.robot.z_motor]
    g_perp = L.gravity * np.linalg.norm(np.cross(zl[0], [0.0, 0.0, 1.0]))
    M_f, C_f, G_f = _planar_lagrange(n, tuple(L.length), tuple(L.mass), tuple(L.com), tuple(L.inertia), g_perp)
    qv, qdv = x[0::2 if level == "P0" else 4], x[1::2 if level == "P0" else 4]
    M = np.array(M_f(*qv), dtype=float)
    bias = np.array(C_f(*qv, *qdv), dtype=float).ravel() + np.array(G_f(*qv), dtype=float).ravel()
    kappa = np.array([[float(zm[i] @ zl[j]) if j < i else 0.0 for j in range(n)] for i in range(n)])
    gear, Im = np.array(spec.model.gear), np.array(spec.model.motor_inertia)
    if level == "P0":
        V = np.diag(gear) + kappa  # row i: ∂s_i/∂q̇
        qdd = np.linalg.solve(M + V.T @ np.diag(Im) @ V, gear * u - bias)
        return qdd, gear * (u - Im * (V @ qdd))
    tJ = x[3::4]  # no damping: τ_T = τ_J
    net = u - tJ / gear
    return np.linalg.solve(M, tJ - bias - kappa.T @ net), tJ


@pytest.mark.parametrize("name", ["reference", "paper"])
@pytest.mark.parametrize("level", ["P0", "P1"])
def test_shipped_specs_give_the_planar_plant(name: str, level: str) -> None:
    spec = frictionless(load_spec(SPECS / f"{name}.toml"))
    spec = dataclasses.replace(spec, plant=dataclasses.replace(spec.plant, level=level))
    n, p = spec.n, np.array(plant_param_values(spec))
    ps = PlantStructure(n, level, quantised=False)
    outputs, gravity = compile_python(build_outputs(ps)), compile_python(build_gravity(ps))
    rng = np.random.default_rng(11)
    for _ in range(4):
        q, qd = rng.uniform(-np.pi, np.pi, n), rng.normal(0, 2, n)
        x = _state(level, q, qd, GEAR * qd + rng.normal(0, 10, n), rng.normal(0, 3, n))
        u = rng.normal(0, 0.1, n)
        truth = outputs(x, u, [0.0, 5e-5], no_pulse(n), p)[0]
        qdd, tJ = _planar_reference(spec, level, x, u)
        _close(truth[1::4], qdd, f"{name} {level}: qdd")
        _close(truth[0::4], tJ, f"{name} {level}: tau_J")
        L = spec.plant.links
        M_f, _, G_f = _planar_lagrange(n, tuple(L.length), tuple(L.mass), tuple(L.com), tuple(L.inertia), L.gravity)
        _close(mass_matrix(n, list(q), list(p)), np.array(M_f(*q), dtype=float), f"{name}: M")
        _close(gravity(x, p)[0], np.array(G_f(*q), dtype=float).ravel(), f"{name}: G")


def _rotor_lagrange(rows: list[dict], motor) -> tuple:
    """Lagrange's equations of T_r = Σ ½ I_m (ω_mi + z_mi·ω_{i−1})² (world-frame axes built from the rotations,
    ω_{i−1} = Σ_{k<i} z_lk q̇_k): returns symbols and (Q_j, P_i) with Q_j = d/dt ∂T_r/∂q̇_j − ∂T_r/∂q_j (the rotors'
    generalised force on the links) and P_i = d/dt ∂T_r/∂ω_mi (I_m ṡ_i)."""
    n = len(rows)
    q, qd, qdd = (sp.symbols(f"{k}0:{n}") for k in ("q", "qd", "qdd"))
    om, omd = sp.symbols(f"om0:{n}"), sp.symbols(f"omd0:{n}")
    Rw = sp.eye(3)
    w = sp.zeros(3, 1)
    T = sp.Integer(0)
    for i, r in enumerate(rows):
        zm = Rw * sp.Matrix(motor[i])  # fixed in frame i − 1
        T += IM * (om[i] + (zm.T * w)[0]) ** 2 / 2
        a = sp.Matrix(r["axis"])
        K = sp.Matrix([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
        Rw = Rw * sp.Matrix(r["rotation"]) * (sp.eye(3) + sp.sin(q[i]) * K + (1 - sp.cos(q[i])) * K * K)
        w += Rw * a * qd[i]

    def ddt(F: sp.Expr) -> sp.Expr:
        return sum((sp.diff(F, q[k]) * qd[k] + sp.diff(F, qd[k]) * qdd[k] + sp.diff(F, om[k]) * omd[k]
                    for k in range(n)), sp.Integer(0))
    Q = [ddt(sp.diff(T, qd[j])) - sp.diff(T, q[j]) for j in range(n)]
    P = [ddt(sp.diff(T, om[i])) for i in range(n)]
    return (q, qd, qdd, om, omd), Q, P


def _world_axes(rows: list[dict], motor, q: np.ndarray) -> tuple[list[list[float]], list[list[float]]]:
    """z_li and z_mi in the base frame at q (z_mi is fixed in frame i − 1)."""
    Rw, zl, zm = np.eye(3), [], []
    for r, m, qi in zip(rows, motor, q, strict=True):
        zm.append(list(Rw @ np.asarray(m)))
        a = np.asarray(r["axis"])
        K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
        Rw = Rw @ np.asarray(r["rotation"]) @ (np.eye(3) + np.sin(qi) * K + (1 - np.cos(qi)) * K @ K)
        zl.append(list(Rw @ a))
    return zl, zm


@pytest.mark.parametrize("level", ["P0", "P1"])
def test_rotor_terms_satisfy_lagrange_on_the_rotor_energy(level: str) -> None:
    """Random non-planar 3-joint arm: the plant's q̈ (and τ_J) solve the link equations M q̈ + b + Q = τ_J
    (Pinocchio's M, b) and the rotor equations P_i = τ_i − τ_Ji/γ (P1; P0: τ_J from it, with ω_m = γ q̇)."""
    n = 3
    rows, gravity, motor = random_arm(n, seed=3)
    p = arm_params(rows, gravity, motor)
    model = pin_model(rows, gravity)
    data = model.createData()
    (q, qd, qdd, om, omd), Q, P = _rotor_lagrange(rows, motor)
    # the Lagrange expressions evaluated in float64 (lambdify; substituting into them took a minute per level)
    args = (*q, *qd, *qdd, *om, *omd)
    Qf, Pf = sp.lambdify(args, Q, "math"), sp.lambdify(args, P, "math")
    dP = sp.lambdify(args[:4 * n], sp.Matrix(P).jacobian(omd), "numpy")  # P is linear in ω̇_m: a constant
    outputs = compile_python(build_outputs(PlantStructure(n, level, quantised=False)))
    rng = np.random.default_rng(8)
    for _ in range(3):
        qv, qdv, omv, tJv = (rng.uniform(-np.pi, np.pi, n), rng.normal(0, 1.5, n), rng.normal(0, 80, n),
                             rng.normal(0, 2, n))
        if level == "P0":
            omv = GEAR * qdv
        u = rng.normal(0, 0.1, n)
        truth = outputs(_state(level, qv, qdv, omv, tJv), u, [0.0, 5e-5], no_pulse(n), p)[0]
        a, tJ = truth[1::4], truth[0::4]
        Mp = pin.crba(model, data, qv)
        Mp = np.triu(Mp) + np.triu(Mp, 1).T
        b = pin.rnea(model, data, qv, qdv, np.zeros(n))
        # the motor accelerations the rotor equations give at the plant's q̈ (P0: γ q̈, the rigid gear)
        known = (*qv, *qdv, *a, *omv)
        if level == "P0":
            omdv = GEAR * a
        else:  # P_i = u_i − τ_Ji/γ is linear in ω̇_m: P(ω̇_m) = P(0) + (∂P/∂ω̇_m) ω̇_m, solve it
            omdv = np.linalg.solve(dP(*known), u - tJv / GEAR - np.asarray(Pf(*known, *np.zeros(n)), dtype=float))
        Qv = np.asarray(Qf(*known, *omdv), dtype=float)
        _close(Mp @ a + b + Qv, tJ, f"{level}: link equations")
        if level == "P0":
            _close(tJ, GEAR * (u - np.asarray(Pf(*known, *omdv), dtype=float)), "P0: (15) solved for tau_J")
            # and h_i is the paper's (17) with the world-frame axes at this q (joint_model.interconnection_torque)
            zl, zm = _world_axes(rows, motor, qv)
            h = [float(interconnection_torque(i, IM, zm, zl, list(a), list(qdv))) for i in range(n)]
            _close(tJ, GEAR * (u - IM * GEAR * a - np.array(h)), "P0: (15) with the printed (17)")
