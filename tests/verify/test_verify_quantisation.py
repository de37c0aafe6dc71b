"""The encoder-quantisation condition Q[j] (docs/conditions.md §8): the certified peak-to-peak gain against
closed forms, an independent assembly of B and worst-case sign sequences; a coarse link encoder DISPROVED and
the simulation indeed chatters; a fine one PROVED and the simulation tracks; remedies that cannot be realised."""

from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np
import pytest
from closed_loop_cases import perturbed_cases
from flint import arb

from mrm_codegen.backends.casadi import jacobian_function
from mrm_codegen.simulate import run_closed_loop
from mrm_codegen.simulate.metrics import steady_mask
from mrm_codegen.verify.linearisation import _meas0, _ref0, joint_blocks
from mrm_codegen.verify.peak_gain import TAIL_FRACTION, float_impulse_sums, peak_gains
from mrm_codegen.verify.quantisation import (
    EncoderResponse,
    _bits_needed,
    encoder_lsbs,
    encoder_responses,
    quantisation_conditions,
)
from mrm_codegen.verify.sampled_loop import period_remedy
from mrm_codegen.verify.verdict import Verdict


def _balls(M: np.ndarray) -> list[list[arb]]:
    return [[arb(float(v)) for v in row] for row in np.atleast_2d(M)]


def with_link_bits(spec, bits: int):
    s = spec.plant.sensors
    return dataclasses.replace(spec, plant=dataclasses.replace(spec.plant, sensors=dataclasses.replace(
        s, link_bits=bits)))




# ------------------------------------------------------------------------------------------------
# the certified gain on systems with a closed form


@pytest.mark.parametrize("a", [0.9, -0.9, 0.999, -0.5])
def test_scalar_system_gain_is_the_geometric_series(a: float) -> None:
    """x+ = a x + w, y = x+: h_k = a^k, so P = sum of the positive terms, N of the negative ones in closed form
    (a > 0: P = 1/(1-a), N = 0; a < 0: P = 1/(1-a^2), N = |a|/(1-a^2)). The certified bounds enclose them from
    above within the tail fraction the iteration stops at (TAIL_FRACTION of the sum), and the lower bounds from
    below."""
    g = peak_gains(_balls(np.array([[a]])), _balls(np.array([[1.0]])), [0])[0]
    P = 1 / (1 - a) if a > 0 else 1 / (1 - a * a)
    N = 0.0 if a > 0 else abs(a) / (1 - a * a)
    assert P <= g.positive[0] <= P + 2 * TAIL_FRACTION * (P + N)
    assert N <= g.negative[0] <= N + 2 * TAIL_FRACTION * (P + N)
    assert g.positive_lower[0] <= P and g.negative_lower[0] <= N
    assert g.positive_lower[0] >= P * (1 - 2 * TAIL_FRACTION) - 2 * TAIL_FRACTION * N


def test_rotation_gain_matches_a_long_float_sum() -> None:
    """A damped rotation (complex pair, |lambda| = 0.99, non-normal in the given basis): the certified l1 sum
    encloses the float sum of 20000 terms (the remainder 0.99^20000 ~ 2e-88 is nothing) from above, within the
    tail fraction."""
    r, th = 0.99, 0.3
    A = r * np.array([[math.cos(th), -5 * math.sin(th)], [math.sin(th) / 5, math.cos(th)]])
    B = np.array([[1.0], [0.2]])
    g = peak_gains(_balls(A), _balls(B), [0, 1])
    for row in (0, 1):
        P, N = float_impulse_sums(A, B, row, 20000)
        assert P[0] * (1 - 1e-12) <= g[row].positive[0] <= P[0] + 2 * TAIL_FRACTION * (P[0] + N[0])
        assert N[0] * (1 - 1e-12) <= g[row].negative[0] <= N[0] + 2 * TAIL_FRACTION * (P[0] + N[0])


@pytest.mark.parametrize("a", [1.0, 1.01, -1.0])
def test_no_certificate_without_a_stable_loop(a: float) -> None:
    """|a| >= 1: the sum diverges (or does not decay); the tail certificate must fail, never return a number."""
    assert peak_gains(_balls(np.array([[a]])), _balls(np.array([[1.0]])), [0]) is None


# ------------------------------------------------------------------------------------------------
# the loop's B and the gains of the reference spec


def test_measurement_jacobian_matches_an_independent_assembly(reference_spec, reference_model, reference_loop) -> None:
    """B = dz+/dw by AD through the loop equals the pieces assembled separately: the controller step's Jacobians
    w.r.t. its meas port (CasADi AD on the step alone) for the controller rows and u, and the ZOH's input column
    (the matrix exponential, SciPy) times du/dw for the plant rows. rel 1e-9: float evaluations of the same
    derivatives by different operation orders (entries up to ~1e4, roundings of 1e-16 relative)."""
    import scipy.linalg

    model = reference_model
    n = reference_spec.n
    state_names = [s.name for s in model.port("state").signals]
    x_c = np.asarray(model.init_casadi.call([ca.DM(_meas0(reference_spec)), ca.DM(_ref0(reference_spec)),
                                             ca.DM(reference_loop.params)])[0]).ravel()
    ins = [x_c, _meas0(reference_spec), _ref0(reference_spec), reference_loop.params]

    def jac(out: str) -> np.ndarray:
        return np.asarray(jacobian_function(model.step_casadi, out, "meas").call([ca.DM(a) for a in ins])[0])

    Sxm, Sum = jac("state_next"), jac("u")
    enc_cols = [c for i in range(n) for c in (3 * i, 3 * i + 1)]   # q_link, theta_motor per joint
    B = reference_loop.measurement_jacobian_float()
    nl = len([nm for nm in reference_loop.names if nm in state_names])
    for k, nm in enumerate(reference_loop.names[:nl]):
        np.testing.assert_allclose(B[k], Sxm[state_names.index(nm), enc_cols], rtol=1e-9, atol=1e-12)
    for i in range(n):
        gear, Im, fb = (reference_spec.model.gear[i], reference_spec.model.motor_inertia[i],
                        reference_spec.plant.friction.fb[i])
        m_eff = reference_loop.inertias[i] + Im * gear**2
        Ac = np.array([[0.0, 1.0, 0.0], [0.0, -gear * fb / m_eff, gear / m_eff], [0.0, 0.0, 0.0]])
        Bd = scipy.linalg.expm(Ac * reference_loop.T)[:2, 2]
        du = Sum[i, enc_cols]
        rows = [nl + 3 * i, nl + 3 * i + 1, nl + 3 * i + 2]
        np.testing.assert_allclose(B[rows[2]], du, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(B[rows[:2]], np.outer(Bd, du), rtol=1e-9, atol=1e-15)


def test_reference_gain_is_reached_by_worst_case_sign_sequences(reference_spec, reference_loop) -> None:
    """The certified bound of u_1 from the link encoder against an independent computation: the float linear loop
    of the independent pieces driven by the worst-case floor-quantiser sequence w_(K-1-k) = -LSB where h_k < 0
    (else 0) reaches y_K = LSB * N_K, which must lie below the certified LSB * N (an upper bound of the whole
    sum) and within 2 TAIL_FRACTION of it (the certified tail is at most TAIL_FRACTION of the sum; K = 60000
    terms leave e^(-7.5) of the slowest mode 1 - alpha_e T)."""
    A = reference_loop.jacobian_float()
    B = reference_loop.measurement_jacobian_float()
    b = joint_blocks(reference_loop)[0]
    Ab, Bb = A[np.ix_(b, b)], B[np.ix_(b, [0, 1])]
    row = b.index(reference_loop.names.index("j1_u_held"))
    resp = encoder_responses(reference_loop)[0][0]
    lq, _ = encoder_lsbs(reference_spec)
    K = 60000
    c = np.zeros(len(b))
    c[row] = 1.0
    h = np.empty(K)
    for k in range(K):                       # h_k = c A^k B e_link, the direct sum
        h[k] = c @ Bb[:, 0]
        c = c @ Ab
    N_direct = float(np.maximum(-h, 0).sum())
    w = np.where(h[::-1] < 0, -lq, 0.0)      # w_j applied at step j; h index K-1-j
    x = np.zeros(len(b))
    for k in range(K):
        x = Ab @ x + Bb[:, 0] * w[k]
    y = x[row]
    assert y == pytest.approx(lq * N_direct, rel=1e-9)
    assert y <= lq * resp.link[1]
    assert y >= lq * resp.link[1] * (1 - 2 * TAIL_FRACTION)
    P_f, N_f = float_impulse_sums(Ab, Bb, row, K)
    assert resp.link[0] >= P_f[0] and resp.link[1] >= N_f[0]


def test_floor_bound_is_the_larger_signed_sum() -> None:
    """Errors in (-LSB, 0]: y in [-(lq Pq + lm Pm), lq Nq + lm Nm], so |y| <= the larger of the two."""
    r = EncoderResponse((3.0, 1.0), (0.5, 2.0), (3.0, 1.0), (0.5, 2.0), 1)
    assert r.bound(0.1, 0.01) == pytest.approx(0.305, rel=1e-6) and r.bound(0.1, 0.01) >= 0.1 * 3 + 0.01 * 0.5
    assert r.bound(0.001, 1.0) == pytest.approx(2.001, rel=1e-6) and r.bound(0.001, 1.0) >= 0.001 + 2.0
    assert r.bound(0.1, 0.01, lower=True) <= 0.305


@pytest.mark.parametrize("x", [0.07403215914275575, 1e-300, 123456789.0, 2.0**-30, 1.0])
def test_outward_rounding_stays_on_the_certified_side(x: float) -> None:
    """Rounding to 7 digits moves an upper bound up and a lower bound down, by at most 1e-6 relative."""
    from decimal import Decimal

    from mrm_codegen.verify.quantisation import outward

    up, down = outward(x, True), outward(x, False)
    assert Decimal(up) >= Decimal(x) >= Decimal(down)
    assert up - down <= 1e-6 * x * 1.0000001


# ------------------------------------------------------------------------------------------------
# verdicts against the simulation


def _steady_max_e(log) -> np.ndarray:
    m = steady_mask(log, start=1.0)
    return np.abs(log.e[m]).max(axis=0)


def test_coarse_link_encoder_is_disproved_and_the_simulation_chatters(reference_spec, reference_loop) -> None:
    """12 bits (LSB 1.5e-3 rad): the certified |u| bound exceeds u_max on both joints (DISPROVED, the remedy
    names the bits), and the simulated loop indeed spends a large share of its samples at +-u_max and loses the
    steady band, on the spec's seed and two 1-4 ulp perturbations (the loop is chaotic at the count level)."""
    spec = with_link_bits(reference_spec, 12)
    conds = quantisation_conditions(spec, reference_loop)
    assert [c.verdict for c in conds] == [Verdict.DISPROVED, Verdict.DISPROVED]
    assert all(c.details["u_quantisation_lower_Nm"] > c.details["u_margin_Nm"] for c in conds)
    assert "link_bits >= " in conds[0].remedy
    for seed, edit in perturbed_cases(2):
        log = run_closed_loop(spec, duration=3.0, seed=seed, edit_params=edit)
        at_limit = np.mean(np.abs(log.u) >= np.array(spec.model.u_max) * (1 - 1e-12), axis=0)
        assert np.all(at_limit > 0.05), (edit, at_limit)
        assert np.all(_steady_max_e(log) > 2e-3), (edit, _steady_max_e(log))


def test_fine_link_encoder_is_proved_and_the_simulation_tracks(reference_spec, reference_loop) -> None:
    """The shipped 19 bits: PROVED on both joints, and the run never touches u_max and stays inside the paper's
    steady |e| band 2e-3 rad after 1 s (no collision pulse before 2 s), on two seeds x two perturbations."""
    conds = quantisation_conditions(reference_spec, reference_loop)
    assert [c.verdict for c in conds] == [Verdict.PROVED, Verdict.PROVED]
    for seed, edit in perturbed_cases(1, seeds=(None, 7)):
        log = run_closed_loop(reference_spec, duration=2.0, seed=seed, edit_params=edit)
        assert np.all(np.abs(log.u) < np.array(reference_spec.model.u_max))
        assert np.all(_steady_max_e(log) < 2e-3), (seed, edit, _steady_max_e(log))


# ------------------------------------------------------------------------------------------------
# remedies that cannot be realised


def test_unrealisable_sampling_period_says_so() -> None:
    text = period_remedy(3.4e-14, "bracket")
    assert text.startswith("no realisable sampling period") and "change the gains" in text
    assert period_remedy(5.76e-4, "bracket").startswith("T < 0.000576")


def test_unrealisable_encoder_says_so() -> None:
    """A gain so large that even 2^-32 of a turn is too coarse: no realisable link encoder; a motor encoder
    alone over the margin: the motor lines (or none, beyond the spec's 100000)."""
    huge = EncoderResponse((1e12, 1e12), (0.0, 0.0), (1e12, 1e12), (0.0, 0.0), 1)
    assert _bits_needed(huge, 0.0, 4, 0.5).startswith("no realisable link encoder")
    fine = EncoderResponse((1e3, 1e3), (0.0, 0.0), (1e3, 1e3), (0.0, 0.0), 1)
    assert _bits_needed(fine, 0.0, 4, 0.5) == ("link_bits >= 14 (LSB < 0.0005 rad at this motor encoder), or lower "
                                               "RISE gains (alpha_iv, beta_iv) or velocity-filter cutoff, as far as "
                                               "rho allows (I3)")
    motor = EncoderResponse((1.0, 1.0), (1e9, 1e9), (1.0, 1.0), (1e9, 1e9), 1)
    assert _bits_needed(motor, 2 * math.pi / 2000, 4, 0.5).startswith("no realisable motor encoder")
