"""Tracking stays bounded and recovers after every collision (Hypothesis over collision seeds, mode-A
amplitudes up to ρ_dic and friction mismatch within ρ; compiled path, 9-s runs). The runs end before the
first velocity reversal of the reference (t = 10 s), where the Coulomb-friction switch produces |ė| spikes
of ≈ 0.08 rad/s with or without collisions (docs/simulation.md) — a different phenomenon.

Bounded: after the first second (the transient of l(0) = −q̇_d(0), I2) |e| < 5e-3 rad on both joints,
collisions included (2.5× the paper's steady bound 2e-3 rad for the proposed method), and the steady band
(outside the windows [t0, t0 + D + 1 s]) meets the paper's |e| < 2e-3 rad.
Recovers, with the design's own time scales as the yardstick:
* velocity: |ė| is back inside the steady |ė| band (for 0.1 s) within 1 s of every pulse's end — the RISE
  velocity loop (|s| ≈ 529 rad/s) rejects the disturbance;
* position: the excursion is transient — where a pulse moved |e| beyond twice the steady band, |e| at the
  next pulse (≥ 2.5 s later) is below half of that peak. The design returns e through l = ė + α_e e → 0,
  i.e. with the time constant 1/α_e = 2 s (e^{−2.5/2} = 0.29 < 0.5).
Both precisions of the generated library (double, and float32 on the same double plant: issue 11 item 5)
must meet the same bounds.
"""

from __future__ import annotations

import numpy as np
import pytest
from closed_loop_cases import with_collisions, with_friction_mismatch
from hypothesis import example, given, settings
from hypothesis import strategies as st

from mrm_codegen.simulate import metrics
from mrm_codegen.simulate.c_loop import run_c
from mrm_codegen.simulate.scenario import make_scenario

DURATION = 9.0
GAP = (2.5, 4.0)


@pytest.mark.parametrize("precision", ["double", "single"])
@settings(max_examples=8, deadline=None)
@example(seed=0, amp_max=0.5, fr=(0.0, -1.0, -1.0, 0.0))  # its last pulse ends 0.76 s before the run does
@given(st.integers(0, 2**31 - 1), st.floats(0.2, 0.5), st.tuples(*[st.floats(-1.0, 1.0)] * 4))
def test_bounded_and_recovers(precision, seed, amp_max, fr):
    spec = with_friction_mismatch(with_collisions(start=1.0, gap=GAP, amplitude=(0.2, amp_max), seed=seed), fr)
    log = run_c(make_scenario(spec, "proposed", DURATION), log_every=4, precision=precision)
    assert len(log.collisions) >= 2
    after = log.t >= 1.0
    assert np.max(np.abs(log.e[after])) < 5e-3
    band_e, band_ed = metrics.steady_band(log, start=1.0)
    assert np.all(band_e < 2e-3), band_e
    rec_velocity = metrics.recovery_times(log, np.full(2, np.inf), band_ed)
    # a pulse ending less than POST_S + DWELL_S before the run ends cannot show its recovery (censored)
    observed = np.array([t0 + dur + metrics.POST_S + metrics.DWELL_S <= log.t[-1] for t0, dur, _, _ in log.collisions])
    assert observed.any()
    assert np.all(rec_velocity[observed] < metrics.POST_S), rec_velocity
    starts = [c[0] for c in log.collisions[1:]] + [log.t[-1]]
    for (t0, dur, _, _), t_next in zip(log.collisions, starts, strict=True):
        w = (log.t >= t0) & (log.t <= t0 + dur + metrics.POST_S)
        peak = np.abs(log.e[w]).max(axis=0)
        at_next = np.abs(log.e[np.searchsorted(log.t, t_next) - 1])
        big = peak > 2 * band_e
        if t_next - (t0 + dur) >= GAP[0]:
            assert np.all(at_next[big] < 0.5 * peak[big]), (t0, peak, at_next, band_e)
