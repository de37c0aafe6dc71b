"""Plant invariants (docs/plant.md §1, §2): the rigid-body terms against the printed closed form, static
equilibrium τ_J = G(q), energy conservation without friction and input, the energy balance with input,
and the 4th-order convergence of the RK4 step."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis_budget import ci_examples
from plant_cases import N, frictionless, functions, integrate, params, reference, state

from mrm_codegen.backends.pyfunc import compile_python
from mrm_codegen.plant.dynamics import arm_at, gravity_torque, param_port
from mrm_codegen.plant.layout import PlantStructure
from mrm_codegen.symbolic.ir import Builder, PortBuilder

G0 = 9.81


def closed_form(spec, q):
    """docs/plant.md §2, typed from there: M, G of the 2R vertical-plane arm (angles from the horizontal)."""
    L = spec.plant.links
    l1 = L.length[0]
    m1, m2 = L.mass
    c1, c2 = L.com
    I1, I2 = L.inertia
    q1, q2 = q
    M11 = I1 + m1 * c1**2 + I2 + m2 * (l1**2 + c2**2 + 2 * l1 * c2 * math.cos(q2))
    M12 = I2 + m2 * (c2**2 + l1 * c2 * math.cos(q2))
    M22 = I2 + m2 * c2**2
    G1 = (m1 * c1 + m2 * l1) * G0 * math.cos(q1) + m2 * c2 * G0 * math.cos(q1 + q2)
    G2 = m2 * c2 * G0 * math.cos(q1 + q2)
    return np.array([[M11, M12], [M12, M22]]), np.array([G1, G2])


@pytest.fixture(scope="module")
def arm_fn():
    """M and G of the symbolic derivation as one numeric function (x, params) -> [M11, M12, M22, G1, G2]."""
    from mrm_codegen.plant.dynamics import state_port

    ps = PlantStructure(N, "P0")
    b = Builder()
    xport, x = state_port(ps)
    pport, P = param_port(ps)
    q = [xi["q"] for xi in x]
    M, G = arm_at(b, P, q, "").M, gravity_torque(b, P, q)
    out = PortBuilder("out", "M and G")
    for k, v in enumerate((M[0, 0], M[0, 1], M[1, 1], G[0], G[1])):
        out.add(f"o{k}", "SI", "", v)
    return compile_python(b.function("arm", "", (), (xport, pport), (out.freeze(),)))


@ci_examples(25)
@given(st.floats(-math.pi, math.pi), st.floats(-math.pi, math.pi))
def test_mass_matrix_and_gravity_match_the_closed_form(arm_fn, q1, q2):
    spec = reference()
    M, G = closed_form(spec, (q1, q2))
    got = arm_fn(state("P0", (q1, q2), (0, 0)), params(spec))[0]
    np.testing.assert_allclose(got, [M[0, 0], M[0, 1], M[1, 1], *G], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("level", ["P0", "P1"])
@pytest.mark.parametrize("q", [(0.0, 0.0), (-0.4, 0.7), (0.5, -1.1)])
def test_static_equilibrium_joint_torque_is_gravity(level, q):
    """At rest with the holding torque u = G/γ: q̈ = 0 and the transmitted torque τ_J = G(q) (docs/plant.md §8, E7)."""
    spec = reference()
    _, outputs, _, _, gravity, _ = functions(level)
    _, G = closed_form(spec, q)
    x = state(level, q, (0, 0), (0, 0), G)
    u = G / np.array(spec.model.gear)
    truth = outputs(x, u, [0.0, 5e-5], [0, 1, 0, 0, 0, 0], params(spec))[0]
    np.testing.assert_allclose(truth[0::4], G, rtol=1e-12)
    np.testing.assert_allclose(truth[1::4], 0.0, atol=1e-12)
    np.testing.assert_allclose(gravity(x, params(spec))[0], G, rtol=1e-12)
    # and the state does not move over a step
    x1 = integrate(level, spec, x, u, 1e-3, 5e-5)
    np.testing.assert_allclose(x1, x, atol=1e-12)


def _energy(level, spec, x):
    return functions(level)[3](x, params(spec))[0][0]


@pytest.mark.parametrize("level,h", [("P0", 5e-5), ("P1", 2.5e-5)])
def test_energy_is_conserved_without_friction_and_input(level, h):
    """Unforced, frictionless, undamped plant: E = link KE + rotor KE (absolute rotor speed, (17)) + gravity
    (+ spring) is constant. Without the rotor reaction on link 1 (docs/plant.md §2) it would not be."""
    spec = frictionless(reference())
    x0 = state(level, (0.3, -0.5), (0.6, -0.9), (40.0, -70.0), (4.0, 1.0))
    E0 = _energy(level, spec, x0)
    x = integrate(level, spec, x0, np.zeros(N), 0.2, h)
    E1 = _energy(level, spec, x)
    assert abs(x[1] - x0[1]) > 1e-2  # the state really moved
    # RK4 energy error ~ (ω h)^4 per unit time; with ω ≈ 900 rad/s (P1 joint 2) and the chosen h this is
    # < 1e-8 of E, the bound leaves a factor ~10 for the nonlinear terms
    assert abs(E1 - E0) <= 1e-7 * abs(E0)


@pytest.mark.parametrize("level,h", [("P0", 5e-5), ("P1", 2.5e-5)])
def test_energy_balance_with_motor_torque(level, h):
    """With a constant motor torque and no friction: ΔE = Σ ∫ τ_i ω_mi dt (the motor's work on the rotor)."""
    spec = frictionless(reference())
    rk4 = functions(level)[0]
    p = params(spec)
    u = np.array([0.05, -0.02])
    x = state(level, (0.1, 0.2), (0.0, 0.0), (0.0, 0.0), (2.0, 0.5))
    E0 = _energy(level, spec, x)
    gear = np.array(spec.model.gear)
    work = 0.0
    for k in range(int(0.1 / h)):
        x_new = rk4(x, u, [k * h, h], [0, 1, 0, 0, 0, 0], p)[0]
        # motor speed on the rotor side (P0: γ q̇; P1: the state ω_m); trapezoidal work, O(h²) accurate
        w = (gear * x.reshape(N, -1)[:, 1] if level == "P0" else x.reshape(N, -1)[:, 2])
        w_new = (gear * x_new.reshape(N, -1)[:, 1] if level == "P0" else x_new.reshape(N, -1)[:, 2])
        work += float(np.sum(u * (w + w_new) / 2)) * h
        x = x_new
    E1 = _energy(level, spec, x)
    assert abs((E1 - E0) - work) <= 1e-4 * abs(work)


@pytest.mark.parametrize("level", ["P0", "P1"])
def test_rk4_converges_at_fourth_order(level):
    """Smooth case (friction with tanh smoothing, a collision pulse): halving h divides the error by 2⁴.

    The pulse pushes joint 1 along its motion (no velocity reversal inside the window: a reversal of the
    light rotor through the tanh band v_s takes only a few steps and is pre-asymptotic at these h)."""
    spec = reference()
    x0 = state(level, (0.1, -0.2), (0.05, -0.1), (5.0, -10.0), (5.3, 0.9))
    u = np.array([0.07, 0.01])
    pulse = np.array([0.002, 0.02, -0.3, 0.0, 0.0, 0.0])
    T = 0.005
    hs = [2.5e-5, 1.25e-5, 6.25e-6]
    ref = integrate(level, spec, x0, u, T, hs[-1] / 8, pulse)
    errs = [np.max(np.abs(integrate(level, spec, x0, u, T, h, pulse) - ref)) for h in hs]
    orders = [math.log2(errs[k] / errs[k + 1]) for k in range(len(errs) - 1)]
    # the pulse's slope kink at t0 lies on a step boundary of every h, so the order is not reduced;
    # observed order 4 ± 0.15 (pre-asymptotic excess ≈ 0.05-0.1)
    assert all(abs(p - 4.0) <= 0.15 for p in orders), (errs, orders)


def test_rigid_gear_mass_matrix_is_spd_with_rotor_terms():
    """The P0 system matrix is M + AᵀI_mA with A = [[γ1, 0], [D, γ2]], D = cos(ε_align) (docs/plant.md §2, (17))."""
    spec = reference()
    q = (0.3, -0.8)
    M, _ = closed_form(spec, q)
    g1, g2 = spec.model.gear
    Im1, Im2 = spec.model.motor_inertia
    D = math.cos(spec.plant.links.misalignment)
    A = np.array([[g1, 0.0], [D, g2]])
    Mtot = M + A.T @ np.diag([Im1, Im2]) @ A
    # the plant's q̈ under a torque equals Mtot⁻¹ (γ u − G) at rest without friction
    spec0 = frictionless(spec)
    _, outputs, *_ = functions("P0")
    u = np.array([0.1, -0.03])
    truth = outputs(state("P0", q, (0, 0)), u, [0, 5e-5], [0, 1, 0, 0, 0, 0], params(spec0))[0]
    _, G = closed_form(spec, q)
    np.testing.assert_allclose(truth[1::4], np.linalg.solve(Mtot, np.array([g1, g2]) * u - G), rtol=1e-10)
    assert np.all(np.linalg.eigvalsh(Mtot) > 0)
