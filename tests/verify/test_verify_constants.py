"""Exact-rational conditions: game feasibility, (C4), Properties 1-3 (parameter parts).

Boundary cases use dyadic values, so the spec floats are the exact rationals the test means: at equality
a strict ">" fails and a "<=" holds; a relative 1e-9 beyond the boundary flips the verdict.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from flint import fmpq
from verify_cases import replace_spec, write_spec

from mrm_codegen.errors import SpecError
from mrm_codegen.spec import load_spec
from mrm_codegen.verify import constants
from mrm_codegen.verify.runner import exit_code
from mrm_codegen.verify.verdict import Verdict, exact, summarize


def _by_id(conds, cid):
    return next(c for c in conds if c.id == cid)


# game feasibility: gamma_p > sqrt(R)/B. gear 128, I_m = 2^-16: B = 512; gamma_p = 2: boundary R = (2*512)^2 = 2^20
DYADIC = {"model__gear": (128.0, 128.0), "model__motor_inertia": (2.0**-16, 2.0**-16),
          "gains__gamma_p": (2.0, 2.0)}


@pytest.mark.parametrize(("R", "verdict"), [
    (2.0**20, Verdict.DISPROVED),                      # equality: gamma_p = sqrt(R)/B exactly
    (2.0**20 * (1 + 1e-9), Verdict.DISPROVED),         # 1e-9 beyond
    (2.0**20 * (1 - 1e-9), Verdict.PROVED),            # 1e-9 inside
])
def test_game_feasibility_at_the_exact_boundary(reference_spec, R, verdict):
    spec = replace_spec(reference_spec, **DYADIC, cost__R=(R, R))
    conds = constants.game_feasibility(spec)
    assert [c.verdict for c in conds] == [verdict, verdict]
    assert conds[0].margin > 0 if verdict is Verdict.PROVED else conds[0].margin <= 0
    assert exit_code(summarize(conds)) == (0 if verdict is Verdict.PROVED else 1)
    if verdict is Verdict.DISPROVED:
        assert "gamma_ip >" in conds[0].remedy


def test_game_feasibility_reference_margin_matches_independent_value(reference_spec):
    c = constants.game_feasibility(reference_spec)[0]
    B = 1 / (1.2e-5 * 100)
    assert c.verdict is Verdict.PROVED
    assert c.margin == pytest.approx(1.9 * B / math.sqrt(1.0) - 1, rel=1e-12)


def test_floats_are_taken_exactly():
    assert exact(0.1) == fmpq(3602879701896397, 2**55)
    assert Fraction(0.1) == Fraction(3602879701896397, 2**55)


def _c4_inputs(spec, i=0):
    return (exact(spec.cost.Q[i]), exact(spec.cost.R[i]), constants.input_gain_exact(spec, i),
            exact(spec.gains.gamma_p[i]))


@pytest.mark.parametrize("form", ["printed", "corrected"])
def test_c4_tool_omegas_prove_both_forms(reference_spec, form):
    conds = [c for c in constants.c4_conditions(reference_spec) if c.id.startswith(f"C4-{form}")]
    assert all(c.verdict is Verdict.PROVED for c in conds)
    w = conds[0].details["omegas"]
    assert w["omega_il"] > 0 and w["omega_ip"] > w["omega_iR"] > 0
    assert conds[0].required == (form == "corrected")


def test_c4_corrected_line_two_boundary(reference_spec):
    """lambda_min(R) >= w_l B^2/w_R: equality holds (>=), a relative 1e-9 beyond fails."""
    Q, R, B, g = _c4_inputs(reference_spec)
    w_R = fmpq(1)
    w_l = R * w_R / (B * B)  # equality on line 2
    for scale, verdict in ((fmpq(1), Verdict.PROVED), (1 + exact(1e-9), Verdict.DISPROVED)):
        wl = w_l * scale
        w = constants.Omegas(wl, w_R, w_R + 2 * wl / (g * g))
        got, margin, lines = constants.check_c4(Q, R, B, g, w, "corrected")
        assert got is verdict, lines
        assert (margin >= 0) == (verdict is Verdict.PROVED)


def test_c4_printed_differs_from_corrected(reference_spec):
    """The printed second line uses w_l/(w_R B^2): omegas valid for it violate the corrected form."""
    Q, R, B, g = _c4_inputs(reference_spec)
    w = constants.choose_omegas(Q, R, B, g, "printed")
    assert constants.check_c4(Q, R, B, g, w, "printed")[0] is Verdict.PROVED
    assert constants.check_c4(Q, R, B, g, w, "corrected")[0] is Verdict.DISPROVED


def test_c4_strict_omega_p_greater_than_omega_r(reference_spec):
    Q, R, B, g = _c4_inputs(reference_spec)
    w = constants.choose_omegas(Q, R, B, g, "corrected")
    equal = constants.Omegas(w.l, w.R, w.R)  # omega_ip = omega_iR violates (C1) and line 3
    assert constants.check_c4(Q, R, B, g, equal, "corrected")[0] is Verdict.DISPROVED


def test_c4_cannot_be_violated_by_a_valid_spec(tmp_path):
    """(C4) is vacuous for Q, R, gamma_p > 0; the loader rejects the only specs that could violate it."""
    with pytest.raises(SpecError, match="cost.Q"):
        load_spec(write_spec(tmp_path, cost__Q="0.0"))


@pytest.mark.parametrize(("true_fb", "verdict"), [
    (0.75, Verdict.PROVED),                      # |0.75 - 0.5| = 0.25 = rho: holds (<=)
    (0.75 * (1 + 1e-9), Verdict.DISPROVED),      # 1e-9 beyond
])
def test_property1_boundary(reference_spec, true_fb, verdict):
    spec = replace_spec(reference_spec, model__fb=(0.5, 0.5), bounds__rho_fb=(0.25, 0.25),
                        plant__friction=replace_spec(reference_spec.plant.friction, fb=(true_fb, true_fb)))
    c = _by_id(constants.property_conditions(spec), "P1[j1]")
    assert c.verdict is verdict
    assert exit_code(summarize([c])) == (0 if verdict is Verdict.PROVED else 1)


OBLIQUE = (0.8, 0.6, 0.0)  # a unit axis in decimals; its binary floats give 0.8^2 + 0.6^2 = 1 + 4.4e-17


def test_property2_oblique_unit_axes_are_proved(reference_spec, tmp_path):
    """The loader accepts (0.8, 0.6, 0); Property 2 must hold for it (it is a unit axis). Taken literally the
    floats give z'z = 1 + 4.4e-17 > 1, the false DISPROVED this guards against."""
    assert _by_id(constants.property_conditions(reference_spec), "P2-axes").verdict is Verdict.PROVED
    z = "[[0.8, 0.6, 0.0], [0.8, 0.6, 0.0]]"
    spec = load_spec(write_spec(tmp_path, robot__z_link=z, robot__z_motor=z))
    assert exact(0.8) ** 2 + exact(0.6) ** 2 > 1  # the premise: literally the dot product exceeds 1
    c = _by_id(constants.property_conditions(spec), "P2-axes")
    assert c.verdict is Verdict.PROVED and c.margin == 0.0  # parallel axes: |D| = 1 exactly on unit vectors


def test_property2_uses_the_direction_of_non_unit_axes(reference_spec):
    """Axes 1e-10 longer than 1 (within the loader's tolerance) mean their direction: parallel ones give
    |D| = 1 exactly (PROVED, margin 0), and an oblique pair gives the cosine of the unit vectors, not of the
    vectors as typed."""
    long = (0.0, 1.0 + 1e-10, 0.0)
    spec = replace_spec(reference_spec, robot__z_link=(long, long), robot__z_motor=(long, long))
    c = _by_id(constants.property_conditions(spec), "P2-axes")
    assert c.verdict is Verdict.PROVED and c.margin == 0.0
    # z_m2 . z_l1 as typed = 0.6 (1 + 1e-10) ; on the unit vectors it is 0.6 (rounded once)
    tilted = (0.8, 0.6 * (1 + 1e-10), 0.0)
    spec = replace_spec(reference_spec, robot__z_link=(long, long), robot__z_motor=(long, tilted))
    c = _by_id(constants.property_conditions(spec), "P2-axes")
    value = c.details["rows"][0]["value"]
    cos = tilted[1] / math.hypot(tilted[0], tilted[1])  # independent: the unit-vector cosine, in floats
    # both sides are a few correctly rounded operations away from the exact cosine: 1e-15 relative
    assert c.verdict is Verdict.PROVED and abs(value - cos) <= 1e-15 * cos
    assert abs(value - 0.6 * (1 + 1e-10)) > 1e-11  # not the dot product of the vectors as typed


def test_property2_zero_axis_is_disproved(reference_spec):
    """Cauchy-Schwarz makes |D|, |Theta| <= 1 for any nonzero axes; a zero axis (no direction, refused by the
    loader, possible in a spec built in code) is the one way to violate Property 2."""
    zero = (0.0, 0.0, 0.0)
    spec = replace_spec(reference_spec, robot__z_motor=(zero, zero))
    c = _by_id(constants.property_conditions(spec), "P2-axes")
    assert c.verdict is Verdict.DISPROVED and c.margin is None


def test_property2_theta_terms_on_oblique_axes(reference_spec):
    """n = 3, link axes not parallel (a spatial arm, which verify decides exactly even though simulate is
    planar): Theta = z_m3 . (z_l1 x z_l2) on unit vectors (z_m3 typed 5e-7 long, inside the loader's
    tolerance), against a float computation on the normalised vectors."""
    zl1, zl2, zm3 = (0.8, 0.6, 0.0), (0.0, 0.6, 0.8), tuple(c * (1 + 5e-7) for c in (0.48, 0.64, 0.6))
    spec = replace_spec(reference_spec, robot__n_joints=3, robot__z_link=(zl1, zl2, (1.0, 0.0, 0.0)),
                        robot__z_motor=(zl1, zl2, zm3))
    c = constants._property2_axes(spec)
    rows = {r["term"]: r["value"] for r in c.details["rows"]}
    a, b, m = (np.array(v) / np.linalg.norm(v) for v in (zl1, zl2, zm3))
    theta = float(m @ np.cross(a, b))  # about 0.36; the vectors as typed would give 5e-7 more (relative)
    assert c.verdict is Verdict.PROVED
    # a dozen float operations on O(1) numbers: 1e-14 relative with a 1e-15 floor is far below 5e-7
    assert abs(rows["|Theta_12^3|"] - theta) <= 1e-15 + 1e-14 * abs(theta)


@pytest.mark.parametrize(("amp", "verdict"), [(0.5, Verdict.PROVED), (0.5 * (1 + 1e-9), Verdict.DISPROVED)])
def test_property3_collision_amplitude_boundary(reference_spec, amp, verdict):
    coll = replace_spec(reference_spec.plant.collisions, amplitude=(0.2, amp))
    spec = replace_spec(reference_spec, plant__collisions=coll)
    c = _by_id(constants.property_conditions(spec), "P3-dic[j1]")
    assert c.verdict is verdict
