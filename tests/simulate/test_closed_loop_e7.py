"""E7 acceptance test, through the real closed loop: at static equilibrium under
gravity the sign-corrected estimate (13) returns the holding torque τ̂_iF = +G_i(q), and
u_i1 (32) = G_i/γ_i + (friction at rest = 0) + B_i⁻¹(q̈_id − α_ie ė_i).

G is the closed form of docs/plant.md §2 (an oracle independent of the plant's Lagrangian code). Checked at the
first sample, before feedback acts, so it does not depend on a chaotic draw; it runs over parameter perturbations
of a few ulp (tests/closed_loop_cases.py) anyway, at no cost: they move these values by ~1e-16 relative."""

from __future__ import annotations

import dataclasses
import math

import pytest
from closed_loop_cases import perturbations
from plant_cases import reference

from mrm_codegen.simulate.closed_loop import run_closed_loop

# its closed loops run through the compiled loop (run_closed_loop's default): not in the quick tier
pytestmark = pytest.mark.compile


def _holding_torque(spec, q1: float, q2: float) -> tuple[float, float]:
    L = spec.plant.links
    g = L.gravity
    g2 = L.mass[1] * L.com[1] * g * math.cos(q1 + q2)
    return (L.mass[0] * L.com[0] + L.mass[1] * L.length[0]) * g * math.cos(q1) + g2, g2


@pytest.mark.parametrize("edit", perturbations(2), ids=str)
@pytest.mark.parametrize("torsion_sign", ["motor_minus_link", "link_minus_motor"])
def test_E7_torque_estimate_is_the_holding_torque_at_rest(torsion_sign, edit):
    spec = reference()
    spec = dataclasses.replace(
        spec, interpretation=dataclasses.replace(spec.interpretation, torsion_sign=torsion_sign),
        plant=dataclasses.replace(spec.plant, collisions=dataclasses.replace(spec.plant.collisions, mode="none")))
    log = run_closed_loop(spec, duration=0.001, log_every=1, quantised=False, edit_params=edit)
    G = _holding_torque(spec, float(log.q[0, 0]), float(log.q[0, 1]))
    for j in range(spec.n):
        tau = float(log.diag_of("tau_F_hat", j)[0])
        assert tau > 0  # the load reaction of (15), not its negative
        # ideal sensors: (13) inverts the plant's (8)+(11) exactly up to rounding amplified by
        # tan' ≈ 1 + (c_F τ)² ≤ 7.3 and 1/(c_F e_F10 δ) cancellation: 1e-9 relative is ample
        assert math.isclose(tau, G[j], rel_tol=1e-9), (j, tau, G[j])
        B = 1.0 / (spec.model.motor_inertia[j] * spec.model.gear[j])
        ed = float(log.diag_of("edot", j)[0])
        u1_expected = G[j] / spec.model.gear[j] + (0.0 - spec.gains.alpha_e[j] * ed) / B  # q̈_d(0) = 0, F̂(0) = 0
        assert math.isclose(float(log.diag_of("u1", j)[0]), u1_expected, rel_tol=1e-9)
