"""The component-matched baselines (docs/baseline.md B3: the ablations "nn" and "p_player") and the strong
existing method (B4: super-twisting on l, tuned at the proposed method's torque total variation).

The B3 laws are checked against the full law of the symbolic source (the IR evaluated from its SymPy
expressions) with the removed term made zero another way: the NN output through zero identifier weights, the
p-player through zero p-actor weights and γ_ip → ∞ (a γ_p so large that 1/γ_p² underflows). The B4 term is
checked against a piecewise hand computation and a few sampled steps against the recurrence written out here.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis_budget import ci_examples
from plant_cases import reference

from mrm_codegen.errors import UserError
from mrm_codegen.pipeline.build import controller_functions
from mrm_codegen.simulate import metrics as mx
from mrm_codegen.simulate.closed_loop import run_closed_loop
from mrm_codegen.simulate.scenario import make_scenario
from mrm_codegen.simulate.super_twisting_tuning import best, tune_super_twisting
from mrm_codegen.symbolic import baseline
from mrm_codegen.symbolic.evaluate import Evaluator
from mrm_codegen.symbolic.layout import Structure, param_layout
from mrm_codegen.symbolic.parameters import param_values

# its closed loops run through the compiled loop (run_closed_loop's default): not in the quick tier
pytestmark = pytest.mark.compile

MEAS = np.array([0.01, 100 * 0.0102, 0.05, -0.02, 100 * -0.0199, 0.01])
REF = np.array([0.0, -0.08, 0.001, 0.0, 0.12, -0.002])
BATCH = 16


def _spec(**interp):
    spec = reference()
    return dataclasses.replace(spec, interpretation=dataclasses.replace(spec.interpretation, **interp))


def _step(st_):
    return controller_functions(st_)[1]  # built once per structure (pipeline/build.py)


def _names(fn, port):
    return [g.name for g in fn.port(port).signals]


def _random_inputs(spec, st_, rng):
    """A batch of states around init's (every weight away from zero), measurements and references; the previous
    position only a few 1e-4 rad/s of velocity off (x_i2 stays near the identifier's centres)."""
    p = np.array(param_values(spec))
    init, step = controller_functions(st_)
    (x0,) = Evaluator(init)(MEAS, REF, p)
    scale = np.array([1e-7 if n.endswith("pos_prev") else 1e-2 for n in _names(step, "state")])
    x = x0 + scale * rng.normal(0.0, 1.0, (BATCH, x0.size))
    meas = MEAS + np.tile([1e-7, 1e-5, 1e-3], 2) * rng.normal(0.0, 1.0, (BATCH, MEAS.size))  # q_link, θ_M, τ_m
    ref = REF + rng.normal(0.0, 1e-2, (BATCH, REF.size))
    return x, meas, ref, np.broadcast_to(p, (BATCH, p.size)).copy()


def _zeroed(x, names, field):
    x = x.copy()
    x[:, [k for k, n in enumerate(names) if n[3:].startswith(field)]] = 0.0
    return x


def _compare(full, abl, names, frozen, x, updated=True):
    """(u, state_next, diag) of the ablated law equal the full law's, except the frozen weights, which keep the
    ablated law's input values (and which the full law updates, if ``updated``)."""
    (u_f, xn_f, d_f), (u_a, xn_a, d_a) = full, abl
    np.testing.assert_allclose(u_a, u_f, rtol=1e-12, atol=1e-300)
    np.testing.assert_allclose(d_a, d_f, rtol=1e-12, atol=1e-300)
    keep = np.array([n[3:].startswith(frozen) for n in names])
    np.testing.assert_allclose(xn_a[:, ~keep], xn_f[:, ~keep], rtol=1e-12, atol=1e-300)
    np.testing.assert_array_equal(xn_a[:, keep], x[:, keep])  # not updated
    if updated:
        assert np.all(xn_f[:, keep] != 0)  # the full law would have updated them


def test_nn_ablation_is_the_full_law_with_zero_identifier_output():
    """B3 "nn": ŵ_ivᵀσ_iv ≡ 0 in (36), (39), (50) and ŵ_iv not updated, RISE (37) kept: at random states with
    non-zero ŵ_iv it gives what the full law gives with ŵ_iv = 0, and it keeps ŵ_iv."""
    spec = reference()
    full_st, abl_st = Structure.from_spec(spec), Structure.from_spec(spec, ("nn",))
    x, meas, ref, p = _random_inputs(spec, full_st, np.random.default_rng(21))
    step_f, step_a = _step(full_st), _step(abl_st)
    names = _names(step_f, "state")
    assert names == _names(step_a, "state") and _names(step_f, "diag") == _names(step_a, "diag")
    full = Evaluator(step_f)(_zeroed(x, names, "w_iv"), meas, ref, p)
    abl = Evaluator(step_a)(x, meas, ref, p)
    _compare(full, abl, names, "w_iv", x)
    d = dict(zip(_names(step_a, "diag"), abl[2].T, strict=True))
    assert np.all(d["j1_u2"] != 0) and np.all(d["j2_u2"] != 0)  # the RISE part of u2 stays


@pytest.mark.parametrize("interp", [{}, {"utility_p": "actor", "ldot_source": "game"}],
                         ids=["reference", "A11-actor-A9c"])
def test_p_player_ablation_is_the_full_law_at_infinite_gamma_p(interp):
    """B3 "p_player": p̂ ≡ 0 in the utility (A11), in the game model of l̇ (A9c) and in the p-actor, whose
    weights are not updated: at random states with non-zero p-actor weights it gives what the full law gives
    with ŵ_ip = 0 and γ_ip = 1e150."""
    spec = _spec(**interp)
    full_st, abl_st = Structure.from_spec(spec), Structure.from_spec(spec, ("p_player",))
    x, meas, ref, p = _random_inputs(spec, full_st, np.random.default_rng(22))
    step_f, step_a = _step(full_st), _step(abl_st)
    names, pnames = _names(step_f, "state"), _names(step_f, "params")
    p_inf = p.copy()
    p_inf[:, [k for k, n in enumerate(pnames) if n.endswith("_gamma_p")]] = 1e150  # γ² finite, (γ p̂)² underflows to 0
    full = Evaluator(step_f)(_zeroed(x, names, "w_p"), meas, ref, p_inf)
    abl = Evaluator(step_a)(x, meas, ref, p)
    _compare(full, abl, names, "w_p", x, updated=False)  # at γ_p → ∞ the p-actor's target (65) is 0 too
    d = dict(zip(_names(step_a, "diag"), abl[2].T, strict=True))
    assert all(np.all(d[f"j{i}_{k}"] == 0) for i in (1, 2) for k in ("p_hat", "p_actor"))
    # the control: at the spec's γ_p and the same weights the full law's p̂ is not zero and ŵ_ip moves
    _, xn_full, d_full = Evaluator(step_f)(x, meas, ref, p)
    assert np.all(dict(zip(_names(step_f, "diag"), d_full.T, strict=True))["j1_p_hat"] != 0)
    w_p = np.array([n[3:].startswith("w_p") for n in names])
    assert np.all(xn_full[:, w_p] != x[:, w_p])


def test_p_player_initial_critic_is_the_no_game_hjb_fit():
    """With the p-player removed the critic starts from the γ_p → ∞ HJB solution, the baseline's w_c0; every
    other parameter is the spec's."""
    spec = reference()
    full, abl = np.array(param_values(spec)), np.array(param_values(spec, ("p_player",)))
    st_ = Structure.from_spec(spec)
    names = param_layout(st_).names()
    is_w = np.array(["_w_c0_" in n for n in names])
    np.testing.assert_array_equal(abl[~is_w], full[~is_w])
    assert np.all(abl[is_w] != full[is_w])
    pv = baseline.baseline_param_values(spec, [0.1, 0.1])
    bnames = baseline.baseline_param_layout(st_).names()
    w_b = [pv[bnames.index(n)] for n, w in zip(names, is_w, strict=True) if w]
    np.testing.assert_array_equal(abl[is_w], w_b)


def test_b3_run_has_no_nn_and_no_p_player():
    """2 s of the closed loop (collision at 2 s excluded): in b3_no_game the identifier and p-actor weights stay
    at their initial 0 and p̂ is 0 at every sample, while the full method's identifier weights move."""
    spec = reference()
    b3 = run_closed_loop(spec, "proposed", 2.0, ("nn", "p_player"), log_every=4)
    full = run_closed_loop(spec, "proposed", 2.0, log_every=4)
    for lg, moves in ((b3, False), (full, True)):
        w_iv = lg.state[:, [k for k, n in enumerate(lg.state_names) if "_w_iv_" in n]]
        assert bool(np.any(w_iv != 0)) == moves
    w_p = b3.state[:, [k for k, n in enumerate(b3.state_names) if "_w_p_" in n]]
    assert np.all(w_p == 0) and all(np.all(b3.diag_of("p_hat", j) == 0) for j in range(2))
    assert np.all(np.isfinite(b3.q))


def test_unknown_ablation_and_ablated_baseline_are_refused():
    with pytest.raises(UserError, match="ablations"):
        make_scenario(reference(), "proposed", 0.01, ("game",))
    with pytest.raises(UserError, match="proposed method only"):
        make_scenario(reference(), "super_twisting", 0.01, ("nn",), baseline_gains=(0.3, 90, 0.3, 90))
    with pytest.raises(UserError, match="baseline_gains"):
        make_scenario(reference(), "super_twisting", 0.01, baseline_gains=(0.3, 0.3))


@ci_examples(60)
@given(st.floats(-2.0, 2.0), st.floats(-1.0, 1.0), st.floats(1e-3, 2.0), st.floats(1e-3, 1.0))
def test_super_twisting_term_piecewise(l, v, k1, phi):
    """Outside the boundary layer the classical −k1 |l|^½ sgn(l) + v, inside the line −k1 l/√φ + v."""
    import sympy as sp

    got = float(baseline.super_twisting_term(sp.Float(l), sp.Float(v), sp.Float(k1), sp.Float(phi)))
    expect = (-k1 * math.sqrt(abs(l)) * math.copysign(1.0, l) if abs(l) >= phi else -k1 * l / math.sqrt(phi)) + v
    assert math.isclose(got, expect, rel_tol=1e-12, abs_tol=1e-14)
    rate = float(baseline.super_twisting_rate(sp.Float(l), sp.Float(k1), sp.Float(phi)))
    assert math.isclose(rate, -k1 * (math.copysign(1.0, l) if abs(l) >= phi else l / phi), rel_tol=1e-12,
                        abs_tol=1e-14)


def test_super_twisting_steps_follow_the_discrete_recurrence():
    """Five samples of the B4 step from init (the IR evaluated from its SymPy source) against the recurrence
    v⁺ = v − T k2 sat(l/φ), u_rob = −k1 √max(|l|, φ) sat(l/φ) + v, u = sat(u1 + u_rob + u3), computed here
    from the step's own l, u1 and u3; the measurements move so that l crosses the layer's edge."""
    spec = reference()
    st_ = Structure.from_spec(spec)
    gains = [0.4, 90.0, 0.6, 120.0]
    init_fn, fn = controller_functions(st_, "super_twisting")
    init, step = Evaluator(init_fn), Evaluator(fn)
    p = np.array(baseline.baseline_param_values(spec, gains, method="super_twisting"))
    T, phi, u_max = spec.controller.sample_period, baseline.ST_BOUNDARY_LAYER, np.array(spec.model.u_max)
    snames, dnames = _names(fn, "state"), _names(fn, "diag")
    (x,) = init(MEAS, REF, p)
    v = np.zeros(2)
    rng = np.random.default_rng(4)
    meas = MEAS.copy()
    seen_inside = seen_outside = False
    for _ in range(5):
        meas = meas + rng.normal(0.0, 2e-4, meas.size)  # l ~ Δq/T: a few 0.1 rad/s, on both sides of φ
        u, xn, d = step(x, meas, REF, p)
        dd = dict(zip(dnames, d, strict=True))
        for j in range(2):
            k1, k2 = gains[2 * j], gains[2 * j + 1]
            lj = dd[f"j{j + 1}_l"]
            s = min(max(lj / phi, -1.0), 1.0)
            seen_inside |= abs(lj) < phi
            seen_outside |= abs(lj) > phi
            u_rob = -k1 * math.sqrt(max(abs(lj), phi)) * s + v[j]
            assert math.isclose(dd[f"j{j + 1}_u_rob"], u_rob, rel_tol=1e-12, abs_tol=1e-15)
            total = dd[f"j{j + 1}_u1"] + u_rob + dd[f"j{j + 1}_u3"]
            assert math.isclose(u[j], min(max(total, -u_max[j]), u_max[j]), rel_tol=1e-12, abs_tol=1e-15)
            v[j] = v[j] - T * k2 * s
            assert math.isclose(xn[snames.index(f"j{j + 1}_v_st")], v[j], rel_tol=1e-12, abs_tol=1e-15)
        x = xn
    assert seen_inside and seen_outside


@pytest.fixture(scope="module")
def tuning():
    return tune_super_twisting(reference(), 2.0)


def test_tuning_budget_is_the_proposed_runs_total_variation(tuning):
    """The budget is the proposed method's u total variation on the same run, as metrics.json computes it."""
    prop = run_closed_loop(reference(), "proposed", 2.0, log_every=4)
    assert list(tuning.target_tv) == mx.joint_metrics(prop)[1]["u_total_variation_Nm_per_s"]
    assert tuning.runs == len(tuning.points) + 2 == 22


def test_tuning_picks_the_best_point_within_budget(tuning):
    """Per joint the chosen gains are those of the run with the smallest mean |e| among the runs whose total
    variation is within the budget (recomputed here over every recorded run), and the final run with them,
    which is the run simulate reports, is within the budget up to 10 % (the other joint's gains may come from
    another run; the joints are only weakly coupled)."""
    pts, target = tuning.points, tuning.target_tv
    for j in range(2):
        feasible = [k for k, q in enumerate(pts) if q.tv[j] <= target[j]]
        assert feasible and tuning.within_budget[j]
        k = min(feasible, key=lambda k: pts[k].mean_abs_e[j])
        assert tuning.chosen_from[j] == k == best(list(pts), list(target), j)[0]
        assert (tuning.gains[2 * j], tuning.gains[2 * j + 1]) == (pts[k].k1[j], pts[k].k2[j])
        assert tuning.final.tv[j] <= 1.1 * target[j]
        # not a degenerate choice: some run of the grid was over the budget
        assert any(q.tv[j] > target[j] for q in pts)
    log = run_closed_loop(reference(), "super_twisting", 2.0, baseline_gains=tuning.gains, log_every=4)
    res, checks = mx.joint_metrics(log)
    assert checks["u_total_variation_Nm_per_s"] == list(tuning.final.tv)
    assert [res[f"joint{j + 1}"]["mean_abs_e"] for j in range(2)] == list(tuning.final.mean_abs_e)
