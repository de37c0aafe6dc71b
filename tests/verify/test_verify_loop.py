"""The spectral radius of the linearised sampled-data loop (I3, docs/conditions.md §6): certificates, their
boundary, and checks against simulations of the loop."""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp
from verify_cases import replace_spec

from mrm_codegen.plant.parameters import link_inertias
from mrm_codegen.verify.linearisation import (
    build_loop,
    independent_linear_loop,
    joint_blocks,
    largest_stable_period,
)
from mrm_codegen.verify.model import ControllerModel
from mrm_codegen.verify.runner import exit_code
from mrm_codegen.verify.sampled_loop import loop_conditions
from mrm_codegen.verify.spectral import certify_radius_above, certify_radius_below, simulate_decay_rate
from mrm_codegen.verify.verdict import Verdict, summarize


def test_link_inertias_match_the_plant_mass_matrix(reference_spec):
    """verify's M_ii(q) is the simulated plant's CRBA evaluated with the plant's own params vector, and equals
    the independent planar Lagrange derivation (tests/planar_lagrange.py) and the closed form of docs/plant.md
    §2 (rel 1e-12: the same float64 quantity by different operation orders, a few roundings of 1e-16)."""
    from planar_lagrange import LinkSymbols, mass_matrix

    from mrm_codegen.plant.parameters import mass_matrix as plant_mass_matrix
    from mrm_codegen.plant.parameters import plant_param_values

    pv = plant_param_values(reference_spec)
    for qv in ([0.0, 0.0], [0.3, -0.7]):
        assert link_inertias(reference_spec, qv) == list(np.diag(plant_mass_matrix(2, qv, pv)))
    L = reference_spec.plant.links
    q = sp.symbols("q0:2")
    M = mass_matrix(q, LinkSymbols(L.length, L.mass, L.com, L.inertia, g_perp=sp.Float(9.81)))
    for qv in ([0.0, 0.0], [0.3, -0.7], [-1.0, 2.0]):
        want = [float(M[i, i].subs(dict(zip(q, qv, strict=True)))) for i in range(2)]
        assert link_inertias(reference_spec, qv) == pytest.approx(want, rel=1e-12)
    assert link_inertias(reference_spec, [0.0, 0.0]) == pytest.approx([0.171, 0.0185], rel=1e-12)  # docs/plant.md §2


def test_reference_loop_is_proved_stable_and_matches_independent_simulation(reference_model, reference_loop):
    conds, analysis = loop_conditions(reference_model)
    assert [c.verdict for c in conds] == [Verdict.PROVED, Verdict.PROVED]
    assert analysis.decoupled
    assert reference_loop.equilibrium_residual == 0.0
    for c, b in zip(conds, analysis.blocks, strict=True):
        d = c.details
        # the enclosure is narrower than a double's spacing here, so the outward-rounded ends may meet the midpoint
        assert d["rho_certified_lower"] <= d["rho_numeric"] <= d["rho_certified_upper"] < 1.0
        assert d["rho_certified_upper"] - d["rho_certified_lower"] <= 4 * np.spacing(1.0)
        # the slow mode is the filtered-error pole 1 - alpha_e T (to first order)
        assert d["rho_numeric"] == pytest.approx(1 - 0.5 * 2.5e-4, abs=1e-7)
        # simulation of the independently assembled linear loop decays at the certified rate
        assert d["simulated_decay_rate"] == pytest.approx(d["rho_numeric"], abs=1e-9)
        # LAPACK's float eigenvalues of the midpoint matrix (an independent solver): backward stable, so off by
        # about n eps ||A_balanced|| / s(lambda) ~ 1e-15..1e-13 (seen: 1.5e-15, differing between BLAS kernels);
        # the certified value must lie within that
        ev = np.linalg.eigvals(analysis.A[np.ix_(b, b)])
        assert np.max(np.abs(ev)) == pytest.approx(d["rho_numeric"], abs=1e-12)
        assert max(abs(z) for z in ev) == pytest.approx(max(abs(v[0] + 1j * v[1]) for v in d["eigenvalues"]),
                                                        abs=1e-12)
    A_ind = independent_linear_loop(reference_model, reference_loop)
    np.testing.assert_allclose(A_ind, reference_loop.jacobian_float(), rtol=0, atol=1e-12 * np.max(np.abs(A_ind)))


def test_nonlinear_closed_loop_map_decays_at_the_linearised_rate(reference_spec):
    """Small-amplitude simulation of the closed-loop map itself (controller step + plant, CasADi, float):
    its growth rate is the spectral radius. The friction sgn is smoothed (A14) so that the map is
    differentiable at rest; the smoothed Coulomb compensation is positive velocity feedback of slope
    (f_s + f_c)/eps = 35 Nm s/rad and makes this variant unstable, which the certificate also finds."""
    spec = replace_spec(reference_spec, interpretation__friction_sgn_smoothing=2e-3)
    model = ControllerModel(spec)
    loop = build_loop(model)
    conds, _ = loop_conditions(model)
    assert all(c.verdict is Verdict.DISPROVED for c in conds)
    b = joint_blocks(loop)[0]
    args = loop.args()
    rng = np.random.default_rng(0)
    z = loop.z0.copy()
    z[b] += 1e-10 * rng.normal(size=len(b))
    logs = []
    for _ in range(3000):
        z = np.asarray(loop.F(z, *args[1:])).ravel()
        d = z - loop.z0
        nrm = float(np.linalg.norm(d[b]))
        logs.append(math.log(nrm / 1e-10))
        z = loop.z0 + d * (1e-10 / nrm)
    rate = math.exp(float(np.mean(logs[1500:])))
    assert rate == pytest.approx(conds[0].details["rho_numeric"], rel=1e-4)


def test_sampling_period_boundary(reference_spec, reference_loop):
    """A period 0.1 % beyond the crossing is DISPROVED (command exit 1), 0.1 % below it PROVED."""
    nyq = 0.5 / 200
    T_star, _ = largest_stable_period(reference_loop, 0, nyq)
    assert 2.5e-4 < T_star < 1e-3
    for T, verdict in ((T_star * (1 + 1e-3), Verdict.DISPROVED), (T_star * (1 - 1e-3), Verdict.PROVED)):
        spec = replace_spec(reference_spec, controller__sample_period=T)
        conds, _ = loop_conditions(ControllerModel(spec))
        assert conds[0].verdict is verdict, (T, conds[0].details["rho_numeric"])
        assert exit_code(summarize(conds)) == (1 if verdict is Verdict.DISPROVED else 0)
        if verdict is Verdict.DISPROVED:
            assert "T <" in conds[0].remedy


def test_structural_unit_eigenvalue_is_unknown(paper_spec):
    """The paper spec: u3 = 0 at rest (zero critic weights), so the I1 invariant leaves an eigenvalue at 1
    to rounding. The certificates cannot place it: UNKNOWN, not a pass."""
    conds, analysis = loop_conditions(ControllerModel(paper_spec))
    assert all(c.verdict is Verdict.UNKNOWN for c in conds)
    assert all(c.details["structural_unit_eigenvalue"] for c in conds)
    assert all(c.details["rho_certified_lower"] < 1 < c.details["rho_certified_upper"] for c in conds)
    assert exit_code(summarize(conds)) == 1


def test_certificates_on_known_matrices():
    from mrm_codegen.verify.ball import to_arb

    def balls(M):
        return [[to_arb(float(v)) for v in row] for row in M]

    J = np.array([[0.9, 1e3], [0.0, 0.9]])  # non-normal, rho = 0.9
    assert certify_radius_below(balls(J), 0.9 * (1 + 1e-6)) and not certify_radius_below(balls(J), 0.9 * (1 - 1e-6))
    assert certify_radius_above(balls(J), 0.9 * (1 - 1e-6)) and not certify_radius_above(balls(J), 0.95)
    R = np.array([[math.cos(0.3), -math.sin(0.3)], [math.sin(0.3), math.cos(0.3)]]) * (1 + 1e-9)
    assert certify_radius_above(balls(R), 1.0) and not certify_radius_below(balls(R), 1.0)
    assert simulate_decay_rate(J, [[0, 1]], steps=4000)[0] == pytest.approx(0.9, rel=1e-3)
