"""The spatial arm (plant/spatial.py: RNEA, CRBA) against Pinocchio, the planar plant and energy conservation.

Tolerance of the Pinocchio comparisons: |ours − Pinocchio|_max ≤ 1e-12 · max(|Pinocchio|_max, 1), per quantity
(M, bias, G, forward dynamics). Both sides compute the same float64 quantity by different operation orders; each
result carries a few hundred roundings of eps = 2.2e-16 relative to the magnitude of its terms (seen: ≤ 1e-15),
and q̈ additionally cond(M) ≤ 700 for these arms, so 1e-12 leaves a factor > 10 of margin while a wrong term (a
missing ω × Iω, a transposed rotation) shows at 1e-3 or more. The floor 1 (in Nm, kg·m², rad/s²) keeps the bound
meaningful where the reference vanishes (a joint that carries no load in some direction); 1e-12 Nm is far below
any physical resolution of the plant (the torque sensor resolves ~1e-3 Nm).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import planar_lagrange as rigid_body
import pytest
import sympy as sp
from spatial_cases import evaluator, pin_model, planar_rows, random_rows, rows_from_model, shipped_rows, urdf_model

from mrm_codegen.plant.spatial import crba, rnea, symbolic_arm
from mrm_codegen.symbolic.ir import Builder

REL = 1e-12


def _close(ours: np.ndarray, ref: np.ndarray, what: str) -> None:
    err, scale = np.abs(ours - ref).max(), max(np.abs(ref).max(), 1.0)
    assert err <= REL * scale, f"{what}: |ours - pinocchio| = {err:.3e} > {REL:g} * {scale:.3e}"


def _cases(spec) -> dict[str, tuple[list[dict], list[float]]]:
    return {"shipped 2-joint": shipped_rows(spec), "random 4-joint": random_rows(4, seed=4),
            "UR5 (example-robot-data)": rows_from_model(urdf_model("ur_description/urdf/ur5_robot.urdf")),
            "Panda arm (example-robot-data)": rows_from_model(urdf_model("panda_description/urdf/panda.urdf", keep=7))}


@pytest.mark.parametrize("case", ["shipped 2-joint", "random 4-joint", "UR5 (example-robot-data)",
                                  "Panda arm (example-robot-data)"])
def test_agrees_with_pinocchio(reference_spec, case: str) -> None:
    rows, gravity = _cases(reference_spec)[case]
    model = pin_model(rows, gravity)
    data = model.createData()
    ev = evaluator(case, rows, gravity)
    n = len(rows)
    rng = np.random.default_rng(12)
    for _ in range(5):
        q, qd, tau = rng.uniform(-np.pi, np.pi, n), rng.normal(0, 2, n), rng.normal(0, 5, n)
        M, bias, G, qdd, _ = ev(q, qd, tau)
        Mp = pin.crba(model, data, q)
        Mp = np.triu(Mp) + np.triu(Mp, 1).T  # Pinocchio fills the upper triangle
        _close(M.reshape(n, n), Mp, f"{case}: M(q)")
        _close(bias, pin.rnea(model, data, q, qd, np.zeros(n)), f"{case}: C(q, qd) qd + G(q)")
        _close(G, pin.computeGeneralizedGravity(model, data, q), f"{case}: G(q)")
        _close(qdd, pin.aba(model, data, q, qd, tau), f"{case}: forward dynamics")


def test_urdf_model_is_the_converted_one() -> None:
    """The Pinocchio model rebuilt from the converted rows is the URDF's (the conversion loses nothing)."""
    urdf = urdf_model("ur_description/urdf/ur5_robot.urdf")
    rebuilt = pin_model(*rows_from_model(urdf))
    q, qd, qdd = np.linspace(-2, 2, 6), np.linspace(1, -1, 6), np.linspace(-3, 3, 6)
    ref = pin.rnea(urdf, urdf.createData(), q, qd, qdd)
    _close(pin.rnea(rebuilt, rebuilt.createData(), q, qd, qdd), ref, "UR5 rebuilt")


@pytest.mark.parametrize("n", [2, 3])
def test_planar_arm_is_a_special_case(reference_spec, n: int) -> None:
    """The Lagrange-derived planar plant (plant/rigid_body.py) and the spatial arm with all axes z agree."""
    L = reference_spec.plant.links
    rng = np.random.default_rng(n)
    length, mass = [*L.length, *rng.uniform(0.1, 0.4, n)][:n], [*L.mass, *rng.uniform(0.2, 2, n)][:n]
    com, inertia = [*L.com, *rng.uniform(0.05, 0.2, n)][:n], [*L.inertia, *rng.uniform(1e-3, 1e-2, n)][:n]
    ev = evaluator(f"planar {n}", planar_rows(length, mass, com, inertia, off_plane=0.02), [0.0, -L.gravity, 0.0])
    q, qd = sp.symbols(f"q0:{n}"), sp.symbols(f"qd0:{n}")
    links = rigid_body.LinkSymbols(length, mass, com, inertia, sp.Float(L.gravity))
    Mq = rigid_body.mass_matrix(q, links)
    planar = sp.lambdify([q, qd], [Mq, rigid_body.coriolis_vector(q, qd, Mq), rigid_body.gravity_vector(q, links)])
    for _ in range(5):
        qv, qdv = rng.uniform(-np.pi, np.pi, n), rng.normal(0, 2, n)
        M, bias, G, _, _ = ev(qv, qdv, np.zeros(n))
        Mr, Cr, Gr = planar(qv, qdv)
        _close(M.reshape(n, n), np.array(Mr, dtype=float), f"planar {n}: M")
        _close(bias, np.array(Cr, dtype=float) + np.array(Gr, dtype=float), f"planar {n}: bias")
        _close(G, np.array(Gr, dtype=float), f"planar {n}: G")


def test_unforced_arm_conserves_energy() -> None:
    """τ = 0, no friction: E = ½ q̇ᵀM(q)q̇ + V(q) is constant, so its change over 1 s of RK4 is the integrator's
    error alone. RK4's global error is O(dt⁴): halving dt must shrink the drift by ≥ 10 (16 asymptotically; 10
    leaves room for the pre-asymptotic range; seen: 29), and at dt = 5 ms the drift stays ≤ 1e-6·|E| (seen:
    1.3e-7·|E|). A model whose bias does work (e.g. the centripetal ω × (ω × c) dropped: 39 J of drift) fails
    both. Terms that do no work (the gyroscopic ω × Iω) cannot show here; the Pinocchio tests catch them."""
    rows, gravity = random_rows(4, seed=4)
    ev = evaluator("random 4-joint", rows, gravity)
    n, rng = len(rows), np.random.default_rng(3)
    x0 = np.concatenate([rng.uniform(-np.pi, np.pi, (4, n)), rng.normal(0, 2, (4, n))], axis=1)  # 4 states
    zero = np.zeros((4, n))

    def rhs(x: np.ndarray) -> np.ndarray:
        return np.concatenate([x[:, n:], ev(x[:, :n], x[:, n:], zero)[3]], axis=1)

    def energy(x: np.ndarray) -> np.ndarray:
        M, _, _, _, V = ev(x[:, :n], x[:, n:], zero)
        return 0.5 * np.einsum("bi,bij,bj->b", x[:, n:], M.reshape(-1, n, n), x[:, n:]) + V[:, 0]

    drift = {}
    for dt in (1e-2, 5e-3):
        x = x0.copy()
        for _ in range(round(1.0 / dt)):
            k1 = rhs(x)
            k2 = rhs(x + dt / 2 * k1)
            k3 = rhs(x + dt / 2 * k2)
            k4 = rhs(x + dt * k3)
            x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        drift[dt] = np.abs(energy(x) - energy(x0)).max()
    scale = np.abs(energy(x0)).max()
    assert drift[5e-3] <= 1e-6 * scale, f"energy drift {drift[5e-3]:.3e} J > 1e-6 * {scale:.3e} J at dt = 5 ms"
    assert drift[1e-2] >= 10 * drift[5e-3], f"drift does not shrink at RK4's order: {drift}"


def test_build_cost_is_linear_rnea_quadratic_crba() -> None:
    """With every link quantity a symbol, RNEA adds a fixed number of assignments per link and CRBA a fixed number
    per (i, j ≤ i) pair, and no assignment grows with n (each link refers to the previous one by name): doubling
    n from 8 to 16 at most doubles RNEA (+10 % for the base terms), at most quadruples CRBA, and the largest
    assignment stays the same size. Expression swell (a link re-expanding its parent) breaks all three."""
    def build(n: int) -> tuple[int, int, int]:
        b, arm = Builder(), symbolic_arm(n)
        q, qd = sp.symbols(f"q0:{n}", real=True), sp.symbols(f"qd0:{n}", real=True)
        crba(b, arm, q)
        k = len(b.body)
        rnea(b, arm, q, qd, None, tag="bias")
        return k, len(b.body) - k, max(sp.count_ops(a.expr) for a in b.body)
    (c8, r8, big8), (c16, r16, big16) = build(8), build(16)
    assert r16 <= 2.1 * r8, f"RNEA assignments {r8} -> {r16} from n = 8 to 16: not linear"
    assert c16 <= 4 * c8, f"CRBA assignments {c8} -> {c16} from n = 8 to 16: not quadratic"
    assert big16 == big8, f"largest assignment grows with n: {big8} -> {big16} operations"
