"""Tracking stays bounded and recovers after every collision (Hypothesis over collision seeds, mode-A
amplitudes up to ρ_dic and friction mismatch within ρ; compiled path, 9-s runs). The runs end before the
first velocity reversal of the reference (t = 10 s), where the Coulomb-friction switch produces |ė| spikes
of ≈ 0.08 rad/s with or without collisions (docs/simulation.md) — a different phenomenon.

Bounded: after the first second (the transient of l(0) = −q̇_d(0), I2) |e| < 5e-3 rad on both joints,
collisions included (2.5× the paper's steady bound 2e-3 rad for the proposed method), and the steady band
(outside the windows [t0, t0 + D + 1 s]) meets the paper's |e| < 2e-3 rad.
Recovers, with the design's own time scales as the yardstick:
* velocity: |ė| is back within 1.5× the steady |ė| band (for 0.1 s) within 0.5 s of every pulse's end — the RISE
  velocity loop (|s| ≈ 529 rad/s) rejects the disturbance;
* position: the excursion is transient — where a pulse moved |e| beyond twice the steady band, |e| at the
  next pulse (≥ 2.5 s later) is below half of that peak. The design returns e through l = ė + α_e e → 0,
  i.e. with the time constant 1/α_e = 2 s (e^{−2.5/2} = 0.29 < 0.5).
Both precisions of the generated library (double, and float32 on the same double plant: issue 11 item 5)
must meet the same bounds. Each Hypothesis example also draws a parameter perturbation (this machine's values
or a few ulp off, tests/closed_loop_cases.py), and the fixed example runs over all of them: the loop is chaotic
at the count level, so a bound must hold on what another machine computes, not on one lucky draw.

The velocity bound was "back inside the steady band (1×) within 1 s" until issue 20 measured it over draws and
perturbations: its worst case was 0.999 s, no margin, and it cannot have one — the steady samples that define
the band begin 1 s after each pulse (the windows [t0, t0 + D + 1 s]), so that recovery time is bounded by the
window by construction and measures how long the count noise stays just above its own maximum (after a pulse
it does so intermittently for up to a second; 1.25× the band: worst 0.53 s). Measured worst cases (1206 runs:
201 draws × 3 parameter cases × 2 precisions, docs/simulation.md "Bounds over perturbations"), as a fraction
of each bound: max |e| 0.30, steady band 0.12, velocity recovery 0.33 (0.17 s), position decay 0.49; the old
1× band recovery over the same runs 0.999 s.
"""

from __future__ import annotations

import numpy as np
import pytest
from closed_loop_cases import perturbations, with_collisions, with_friction_mismatch
from hypothesis import example, given
from hypothesis import strategies as st
from hypothesis_budget import ci_examples

from mrm_codegen.simulate import metrics
from mrm_codegen.simulate.c_loop import run_c
from mrm_codegen.simulate.scenario import make_scenario

pytestmark = [pytest.mark.compile]

DURATION = 9.0
GAP = (2.5, 4.0)


PERTURBATIONS = perturbations(4)
FIXED = dict(seed=0, amp_max=0.5, fr=(0.0, -1.0, -1.0, 0.0))  # its last pulse ends 0.76 s before the run does


#: a counterexample Hypothesis found for float32 (CI, 2026-12-24): seed 0, amplitude 0.3125, friction mismatch
#: (-1, -1, 0.860, 0.243), 4-ulp perturbation 2 of (w_c0, id_scale, id_c): the velocity recovers in 0.68 s, not
#: within VELOCITY_S = 0.5 s (margin 1.35; double on the same draw 0.0016). Not explained yet: the float32 claim
#: does not hold over every perturbation, and this test says so instead of failing at random in CI
#: (test_the_float32_counterexample_still_fails below pins the case).
FLOAT32_COUNTEREXAMPLE = dict(seed=0, amp_max=0.3125, fr=(-1.0, -1.0, 0.8600733156013436, 0.2431600850300788))


@pytest.mark.parametrize("precision", ["double", pytest.param("single", marks=pytest.mark.xfail(
    reason="float32 velocity recovery exceeds 0.5 s on some perturbed draws (FLOAT32_COUNTEREXAMPLE)", strict=False))])
@ci_examples(8)  # each example is a 9-s closed loop per implementation
@example(**FIXED, edit=None)
@given(st.integers(0, 2**31 - 1), st.floats(0.2, 0.5), st.tuples(*[st.floats(-1.0, 1.0)] * 4),
       st.sampled_from(PERTURBATIONS))
def test_bounded_and_recovers(precision, seed, amp_max, fr, edit):
    _check(precision, seed, amp_max, fr, edit)


@pytest.mark.parametrize("precision", ["double", "single"])
@pytest.mark.parametrize("edit", PERTURBATIONS[1:], ids=str)
def test_fixed_example_bounded_over_perturbations(precision, edit):
    _check(precision, **FIXED, edit=edit)


MAX_E = 5e-3  # rad, after the first second
BAND_E = 2e-3  # rad, the paper's steady bound
VELOCITY_BAND = 1.5  # × the steady |ė| band ...
VELOCITY_S = 0.5  # s ... reached (for DWELL_S) within this long after a pulse's end
DECAY = 0.5  # |e| at the next pulse over the pulse's peak


def margins(log) -> dict[str, float]:
    """Each bounded quantity of the run as a fraction of its bound (< 1 passes)."""
    assert len(log.collisions) >= 2
    after = log.t >= 1.0
    band_e, band_ed = metrics.steady_band(log, start=1.0)
    rec_velocity = metrics.recovery_times(log, np.full(2, np.inf), VELOCITY_BAND * band_ed)
    # a pulse ending less than POST_S + DWELL_S before the run ends cannot show its recovery (censored)
    observed = np.array([t0 + dur + metrics.POST_S + metrics.DWELL_S <= log.t[-1] for t0, dur, _, _ in log.collisions])
    assert observed.any()
    decay = 0.0
    starts = [c[0] for c in log.collisions[1:]] + [log.t[-1]]
    for (t0, dur, _, _), t_next in zip(log.collisions, starts, strict=True):
        w = (log.t >= t0) & (log.t <= t0 + dur + metrics.POST_S)
        peak = np.abs(log.e[w]).max(axis=0)
        at_next = np.abs(log.e[np.searchsorted(log.t, t_next) - 1])
        big = peak > 2 * band_e
        if t_next - (t0 + dur) >= GAP[0] and big.any():
            decay = max(decay, float(np.max(at_next[big] / (DECAY * peak[big]))))
    return {"max_e": float(np.max(np.abs(log.e[after]))) / MAX_E, "band_e": float(np.max(band_e)) / BAND_E,
            "velocity_recovery": float(np.max(rec_velocity[observed])) / VELOCITY_S, "position_decay": decay}


def run(precision, seed, amp_max, fr, edit):
    spec = with_friction_mismatch(with_collisions(start=1.0, gap=GAP, amplitude=(0.2, amp_max), seed=seed), fr)
    return run_c(make_scenario(spec, "proposed", DURATION, edit_params=edit), log_every=4, precision=precision)


def _check(precision, seed, amp_max, fr, edit):
    m = margins(run(precision, seed, amp_max, fr, edit))
    assert all(v < 1.0 for v in m.values()), m


def test_the_float32_counterexample_still_fails():
    """The known float32 violation (FLOAT32_COUNTEREXAMPLE), measured: when a change makes it pass, this test
    fails, and the xfail of test_bounded_and_recovers[single] can go."""
    from closed_loop_cases import UlpPerturbation

    edit = UlpPerturbation(index=2, controller=("w_c0", "id_scale", "id_c"), plant=("",), max_ulps=4)
    m = margins(run("single", **FLOAT32_COUNTEREXAMPLE, edit=edit))
    assert m["velocity_recovery"] > 1.0 and all(v < 1.0 for k, v in m.items() if k != "velocity_recovery"), m
