"""Collisions (docs/plant.md §4): seeded schedules, bounded smooth pulses (|d_ic| ≤ ρ_dic in mode A), mode B on
the link side, and the collision-free run."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from closed_loop_cases import perturbations
from hypothesis import given
from hypothesis import strategies as st
from hypothesis_budget import ci_examples
from plant_cases import reference

from mrm_codegen.plant import collisions as col
from mrm_codegen.simulate.closed_loop import run_closed_loop

# its closed loops run through the compiled loop (run_closed_loop's default): not in the quick tier
pytestmark = pytest.mark.compile


def _c(**kw):
    return dataclasses.replace(reference().plant.collisions, **kw)


@ci_examples(50)
@given(st.integers(0, 2**31 - 1))
def test_schedule_is_seeded_bounded_and_non_overlapping(seed):
    spec = reference()
    c = spec.plant.collisions
    a = col.schedule(c, 2, 80.0, seed)
    assert a == col.schedule(c, 2, 80.0, seed)  # reproducible
    assert a[0].t0 == c.start
    for p, nxt in zip(a, a[1:], strict=False):
        assert c.gap[0] <= nxt.t0 - (p.t0 + p.duration) <= c.gap[1]
    for p in a:
        assert c.duration[0] <= p.duration <= c.duration[1]
        assert c.amplitude[0] <= abs(p.amplitude) <= c.amplitude[1] <= max(spec.bounds.rho_dic)
        assert p.t0 + p.duration <= 80.0 and p.joint in (0, 1)
    # different seeds give different schedules (the generator is really seeded)
    assert a != col.schedule(c, 2, 80.0, seed + 1)


def test_mode_none_gives_no_pulses():
    assert col.schedule(_c(mode="none"), 2, 80.0) == []


def test_half_sine_shape():
    import sympy as sp

    t = sp.Symbol("t")
    f = sp.lambdify(t, col.half_sine(t, 1.0, 0.04, 0.3))
    # zero outside the pulse (after it, a·sin(π) in floating point: below 1e-16 a)
    assert f(0.999) == 0.0 and abs(f(1.041)) <= 1e-15 * 0.3
    assert math.isclose(f(1.02), 0.3, rel_tol=1e-12)
    assert math.isclose(f(1.01), 0.3 * math.sin(math.pi / 4), rel_tol=1e-12)


def _spec(mode: str):
    s = reference()
    c = dataclasses.replace(s.plant.collisions, mode=mode, start=0.1, gap=(0.1, 0.2))
    return dataclasses.replace(s, plant=dataclasses.replace(s.plant, collisions=c))


@pytest.mark.parametrize("edit", perturbations(2), ids=str)
def test_simulated_disturbances_mode_a_and_b(edit):
    """In the closed loop the plant sees exactly the scheduled pulses: mode A as motor-side d_c bounded by
    ρ_dic, mode B as link-side τ_ext, and nothing in between. The pulses are functions of time only, so this holds
    on every draw of the loop: also with the parameters a few ulp off (tests/closed_loop_cases.py)."""
    for mode in ("A", "B"):
        log = run_closed_loop(_spec(mode), duration=0.8, edit_params=edit)
        on, off = (log.d_c, log.tau_ext) if mode == "A" else (log.tau_ext, log.d_c)
        assert np.all(off == 0.0)
        assert np.max(np.abs(log.d_c)) <= max(reference().bounds.rho_dic)
        expect = np.zeros_like(on)
        for t0, dur, j, a in log.collisions:
            s = np.clip((log.t - t0) / dur, 0.0, 1.0)
            expect[:, j] += a * np.sin(np.pi * s)
        np.testing.assert_allclose(on, expect, atol=1e-12)
        assert len(log.collisions) >= 3 and np.max(np.abs(on)) > 0.1
