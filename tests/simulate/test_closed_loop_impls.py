"""Closed-loop trajectories with the generated C (flat API) and NumPy controllers against the symbolic
reference (the controller evaluated from its SymPy expressions), over seeds, collision schedules and
friction mismatch within ρ (Hypothesis).

Tolerances:
* ideal sensors — the three loops evaluate the same operations up to rounding; the closed loop is
  smooth except for sgn(e_iv) in (38) and sgn(x2) in (16), where a differently rounded decision moves u2
  by at most 2 η_iv1 T/B = 6e-8 Nm for one sample. Observed differences: ≤ 1e-12 Nm in u, 1e-15 rad in q
  over 0.2-0.4 s with collisions. Bounds: 1e-6 Nm and 1e-9 rad (any modelling difference, e.g. a missing
  term, shows up above 1e-5). The compiled loop's elementary functions are the simulation's deterministic
  kernels (docs/simulation.md, "Deterministic math": ≤ 1.53 ulp per call against NumPy's < 1 ulp, the same
  rounding level); observed with them: ≤ 1e-13 Nm, 6e-16 rad over 0.4 s, so the bounds stand;
* quantised encoders — the first differently rounded floor() moves a reading by one count, after which
  the loops see different quantisation noise: agreement then is at the level of the closed loop's
  response to encoder noise. Observed: ≤ 6e-5 rad (5 link counts). Bound: 2.5e-4 rad (≈ 20 counts,
  a quarter of the steady |e| bound 1e-3 rad of the run), and mean |e| within 25 %.
* the float32 library (``precision="single"``) in the same loop, same plant — ideal sensors: every sample
  rounds meas, ref, params and state to float (relative 2^-24 = 6e-8); the largest input is the motor angle
  θ_M ≈ γ q ≈ 80 rad, whose rounding (5e-6 rad) is seen through (2)/(13) as a torque-estimate error, and the
  filters and integrators accumulate such roundings. Observed: ≤ 4e-6 Nm in u on most draws, 1.25e-4 Nm on one
  Hypothesis draw, 1.5e-7 rad in q over 0.2 s. Bounds: in u, per joint, the manifest's float32 error estimate
  of the step's u (``single_sampled``, 6.7e-4 and 9.3e-4 Nm: the largest one-step rounding bound at 256
  physical inputs; the one-step error *measured* there reaches 1.4e-4 Nm, so an earlier fixed 1e-4 Nm was
  below what a single float32 step does); in q, 2e-6 rad — a sixth of one link encoder count (1.2e-5 rad).
  What it still catches: |u| reaches about 0.74 Nm in these runs (a 1.0005 scaling of u showed 3.7e-4 Nm),
  so a float32 library off by more than about 0.1 % of u, or missing any term of that size, fails. The
  state is not compared
  element-wise: values that cross zero (û3, p̂) have no useful relative error in float32. Quantised
  encoders: the same bounds as double (the loops diverge at the count level either way; observed 3.6e-5 rad).
* the quantised comparison runs each draw with this machine's parameters and three perturbations of a few ulp
  (tests/closed_loop_cases.py): where the loops part is a chaotic draw, so the bounds must hold on the draws
  another machine makes. Worst over 6 draws x 5 cases x 3 loops (the two here and four random draws):
  |Δq| 3.2e-5 rad (13 % of the bound), mean |e| 3.3 % apart (13 % of the 25 %).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from closed_loop_cases import perturbations, with_collisions, with_friction_mismatch
from hypothesis import HealthCheck, given
from hypothesis import strategies as st
from hypothesis_budget import ci_examples
from plant_cases import reference
from tests_paths import ROOT

from mrm_codegen.simulate.c_loop import run_c
from mrm_codegen.simulate.python_loop import run_python
from mrm_codegen.simulate.scenario import make_scenario

pytestmark = [pytest.mark.slow, pytest.mark.compile]

DURATION = 0.2
F32_DQ = 2e-6  # rad: float32 library vs the reference, ideal sensors (module docstring)


def _f32_du() -> np.ndarray:
    """Per joint [Nm]: the manifest's float32 error estimate of the step's u (module docstring)."""
    manifest = json.loads((ROOT / "generated" / "manifest.json").read_text())
    step = next(f for f in manifest["functions"] if f["name"] == "step")
    u = next(p for p in step["outputs"] if p["name"] == "u")
    return np.array([s["error_budget"]["single_sampled"] for s in u["signals"]])


def _scenarios(draws, quantised: bool, edits=(None,)):
    out = []
    for seed, start, gap, fr in draws:
        spec = with_friction_mismatch(with_collisions(start=start, gap=(gap, 2 * gap), seed=seed), fr)
        out += [make_scenario(spec, "proposed", DURATION, quantised=quantised, edit_params=e) for e in edits]
    return out


draw = st.tuples(st.integers(0, 10_000), st.floats(0.0, 0.1), st.floats(0.02, 0.08),
                 st.tuples(*[st.floats(-1.0, 1.0)] * 4))


# each example is three closed-loop runs of every implementation (minutes): three examples under ci; a draw
# of three scenarios can trip too_slow on a loaded machine
@ci_examples(3, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(draw, min_size=3, max_size=3))
def test_generated_controllers_match_symbolic_ideal_sensors(draws):
    scens = _scenarios(draws, quantised=False)
    ref = run_python(scens, "symbolic")
    npy = run_python(scens, "numpy")
    for s, r, n in zip(scens, ref, npy, strict=True):
        c = run_c(s)
        for other in (n, c):
            assert np.max(np.abs(other.u - r.u)) <= 1e-6
            assert np.max(np.abs(other.q - r.q)) <= 1e-9
            assert np.max(np.abs(other.state - r.state) / (1 + np.abs(r.state))) <= 1e-6
        c32 = run_c(s, precision="single")
        assert np.all(np.max(np.abs(c32.u - r.u), axis=0) <= _f32_du())
        assert np.max(np.abs(c32.q - r.q)) <= F32_DQ
        assert np.max(np.abs(r.d_c)) > 0 or not s.pulses  # collisions really happened


def test_generated_controllers_match_symbolic_quantised():
    draws = [(1, 0.02, 0.05, (0.5, 0.5, 0.5, 0.5)), (7, 0.05, 0.03, (-0.3, 1.0, -1.0, 0.2))]
    scens = _scenarios(draws, quantised=True, edits=perturbations(3))  # one vectorised batch: ~free in time
    ref = run_python(scens, "symbolic")
    npy = run_python(scens, "numpy")
    for s, r, n in zip(scens, ref, npy, strict=True):
        for other in (n, run_c(s), run_c(s, precision="single")):
            assert np.max(np.abs(other.q - r.q)) <= 2.5e-4
            m_r, m_o = np.mean(np.abs(r.e), axis=0), np.mean(np.abs(other.e), axis=0)
            np.testing.assert_allclose(m_o, m_r, rtol=0.25)


def test_reference_is_shipped_spec_structure():
    """The comparisons run the shipped reference structure (the one `generate` writes)."""
    s = make_scenario(reference(), "proposed", DURATION)
    assert s.st.ablations == () and s.ps.level == reference().plant.level
