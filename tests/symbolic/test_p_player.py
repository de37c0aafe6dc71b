"""The p-player's inertness (docs/conditions.md §4): the closed form R/(2B²γ_p²) of the relative change of the scalar
game's value against the exact formula in 50-digit mpmath at the shipped specs' values, and the doc's table
against the formula evaluated from the spec files (so the doc cannot go stale)."""

from __future__ import annotations

import mpmath
import pytest
from tests_paths import ROOT

from mrm_codegen.symbolic.parameters import p_player_relative_change, scalar_game_value
from mrm_codegen.validation import load_valid_spec

SPECS = ("specs/reference.toml", "specs/paper.toml")
DOC = ROOT / "docs" / "conditions.md"
BEGIN, END = "<!-- p-player table: tests/symbolic/test_p_player.py -->", "<!-- end p-player table -->"


def _joint_values(path: str):
    spec = load_valid_spec(str(ROOT / path))
    for i in range(spec.n):
        yield i, spec.model.motor_inertia[i], spec.model.gear[i], spec.cost.Q[i], spec.cost.R[i], spec.gains.gamma_p[i]


def _exact(Im: float, gear: float, Q: float, R: float, g: float) -> mpmath.mpf:
    """P/P₀ − 1 with P = √(Q/(B²/R − 1/γ²)), P₀ = √(QR)/B, every input the exact value of its double."""
    with mpmath.workdps(50):
        B = 1 / (mpmath.mpf(Im) * mpmath.mpf(gear))
        Q, R, g = mpmath.mpf(Q), mpmath.mpf(R), mpmath.mpf(g)
        return mpmath.sqrt(Q / (B**2 / R - 1 / g**2)) / (mpmath.sqrt(Q * R) / B) - 1


def _r_for(change: float, B: float, g: float) -> float:
    """The R at which P/P₀ − 1 = change: (1 − x)^(−1/2) = 1 + change, x = R/(B²γ²)."""
    return (1 - (1 + change) ** -2) * B * B * g * g


def table_rows() -> list[str]:
    rows = []
    for path in SPECS:
        for i, Im, gear, Q, R, g in _joint_values(path):
            B = 1.0 / (Im * gear)
            x = R / (B * B * g * g)
            cells = [f"`{path}`", str(i + 1), f"{B:.4g}", f"{R:g}", f"{g:g}", f"{B * B / R:.4g}", f"{1 / g**2:.4g}",
                     f"{x:.4g}", f"{float(_exact(Im, gear, Q, R, g)):.4g}", f"{x / 2:.4g}", f"{_r_for(0.01, B, g):.3g}",
                     f"{_r_for(0.1, B, g):.3g}", f"{B * B * g * g:.4g}"]
            rows.append("| " + " | ".join(cells) + " |")
    return rows


@pytest.mark.parametrize("path", SPECS)
def test_closed_form_against_the_exact_formula_in_mpmath(path):
    for _, Im, gear, Q, R, g in _joint_values(path):
        B = 1.0 / (Im * gear)
        x = R / (B * B * g * g)
        exact = _exact(Im, gear, Q, R, g)
        assert 0 < x < 1e-6  # B²/R ≫ 1/γ_p²: the premise of "inert"
        assert abs(x / 2 - exact) <= x * x  # x/2 + 3x²/8 + …: the closed form's error is second order
        assert abs(x / 2 - exact) / exact < 2 * x
        assert p_player_relative_change(R, B, g) == pytest.approx(float(exact), rel=1e-14)
        # the same number from the value the initialisation uses (symbolic/parameters.py)
        P, P0 = scalar_game_value(Q, R, B, g), (Q * R) ** 0.5 / B
        assert P / P0 - 1 == pytest.approx(float(exact), rel=1e-6)  # float cancellation: ~1e-16/2e-7


def test_relative_change_keeps_its_digits_and_refuses_an_infeasible_game():
    for x in (1e-12, 1e-3, 0.5, 0.99):
        with mpmath.workdps(50):
            exact = (1 - mpmath.mpf(x)) ** mpmath.mpf(-0.5) - 1
        assert p_player_relative_change(x, 1.0, 1.0) == pytest.approx(float(exact), rel=1e-13)
    with pytest.raises(ValueError):
        p_player_relative_change(1.0, 1.0, 1.0)


def test_doc_table_is_the_formula_evaluated_from_the_specs():
    text = DOC.read_text(encoding="utf-8")
    block = text[text.index(BEGIN) + len(BEGIN):text.index(END)].strip().splitlines()
    expected = table_rows()
    assert block[2:] == expected, "docs/conditions.md §4 p-player table, expected:\n" + "\n".join(expected)
    _, Im, gear, Q, R, g = next(_joint_values(SPECS[0]))
    rounded = f"{float(_exact(Im, gear, Q, R, g)):.0e}".replace("e-0", "e-")
    assert f"at R = {R:g} the p-player changes P, ŵ_c(0) and û3's gain by {rounded}" in " ".join(text.split())
