"""Statistics over seeds (``simulate --seeds``): the t-interval, the Wilcoxon p, Holm and the pairing against
independent computations on synthetic data; the per-seed records, summaries and comparisons; the seeds'
scenarios; the stderr lines of runs that lost tracking."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from plant_cases import reference
from scipy import stats as sps

from mrm_codegen.simulate import seeds as sd
from mrm_codegen.simulate import statistics as st
from mrm_codegen.simulate.scenario import make_scenario, reseeded


def _exact_signed_rank_p(d: np.ndarray) -> float:
    """Two-sided p of the signed-rank statistic by enumerating all 2^n sign patterns (distinct |d|, no 0)."""
    ranks = sps.rankdata(np.abs(d))
    w = ranks[d > 0].sum()
    null = np.array([sum(r for r, s in zip(ranks, signs, strict=True) if s)
                     for signs in itertools.product((False, True), repeat=len(d))])
    return min(1.0, 2 * min(np.mean(null <= w), np.mean(null >= w)))


@pytest.mark.parametrize("n", [2, 5, 20])
def test_t_interval_is_scipys(n):
    x = np.random.default_rng(n).lognormal(-9, 0.3, n)
    got = st.t_interval(list(x))
    lo, hi = sps.t.interval(0.95, n - 1, loc=x.mean(), scale=sps.sem(x))
    assert got["n"] == n and got["mean"] == pytest.approx(x.mean(), rel=1e-14)
    assert (got["lo"], got["hi"]) == pytest.approx((lo, hi), rel=1e-12)
    assert got["half_width"] == pytest.approx((hi - lo) / 2, rel=1e-12)


def test_t_interval_of_one_or_no_value_or_none():
    assert st.t_interval([3.0])["mean"] == 3.0 and st.t_interval([3.0])["half_width"] is None
    assert st.t_interval([])["mean"] is None and st.t_interval([None, float("nan")])["n"] == 0
    assert st.t_interval([1.0, None, 3.0])["mean"] == 2.0  # None and non-finite are not values


@pytest.mark.parametrize("n,shift", [(5, 0.0), (8, 0.3), (10, 1.0), (12, -0.5)])
def test_wilcoxon_p_is_the_exact_enumeration(n, shift):
    rng = np.random.default_rng(100 + n)
    x = rng.normal(shift, 1.0, n)
    y = rng.normal(0.0, 1.0, n)
    p, method = st.wilcoxon(list(x), list(y))
    assert method == "exact"
    assert p == pytest.approx(_exact_signed_rank_p(x - y), rel=1e-9)


def test_wilcoxon_with_zeros_or_ties_uses_the_approximation_and_all_equal_is_p_1():
    x = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    p, method = st.wilcoxon(x, x - np.array([0.0, 1.0, -2.0, 3.0, 4.0, 1.0]))  # a zero and a tie in |d|
    assert method == "approx" and 0 < p <= 1
    assert st.wilcoxon(x, x) == (1.0, "all equal") and st.wilcoxon([], []) == (None, None)


def test_holm_is_the_step_down_procedure():
    """Adjusted p ≤ α exactly for the hypotheses Holm's step-down rejects at α (its definition), for many α."""
    rng = np.random.default_rng(7)
    p = list(rng.uniform(0, 0.08, 12)) + [None]
    adj = st.holm(p)
    assert adj[-1] is None
    finite = [v for v in p if v is not None]
    order = np.argsort(finite)
    m = len(finite)
    for alpha in np.linspace(0.001, 0.1, 60):
        rejected = set()
        for rank, k in enumerate(order):
            if finite[k] > alpha / (m - rank):
                break
            rejected.add(int(k))
        assert {k for k, a in enumerate(adj[:-1]) if a <= alpha} == rejected
    assert all(a >= v for a, v in zip(adj[:-1], finite, strict=True)) and max(adj[:-1]) <= 1


def test_relative_change_pairs_by_seed_and_skips_invalid_seeds():
    x = [2.0, 3.0, None, 5.0, 1.5, 4.0]
    y = [1.0, 2.0, 1.0, float("nan"), 1.0, 0.0]
    r = st.relative_change(x, y)
    # seeds 0, 1, 4 are pairs; seed 2 (x missing), 3 (y non-finite), 5 (y = 0) are not
    assert r["per_seed"] == [1.0, 0.5, None, None, 0.5, None]
    assert r["n"] == 3 and r["mean"] == pytest.approx(2.0 / 3)
    assert r["wilcoxon_p"] == st.wilcoxon([2.0, 3.0, 1.5], [1.0, 2.0, 1.0])[0]


def _rec(e1: float, e2: float, lost2: bool = False, diverged: bool = False) -> dict:
    """A synthetic seed record (:func:`seeds.seed_record`) of a 2-joint run."""
    if diverged:
        return sd.seed_record({"diverged": {"t_s": 1.5, "joint": 1, "reason": "test"}}, None, None, 2)
    j = {"joint1": {k: e1 for k in sd.TRUTH_KEYS}, "joint2": {k: e2 for k in sd.TRUTH_KEYS}}
    checks = {"tracking_lost": [False, lost2], "max_abs_e": [0.1, 9.0 if lost2 else 0.1],
              "reference_amplitude": [0.5, 0.8]}
    return sd.seed_record(j, {k: {kk: v * 2 for kk, v in d.items() if kk in sd.SENSOR_KEYS} for k, d in j.items()},
                          checks, 2)


def test_statistics_exclude_lost_and_diverged_seeds_and_count_them():
    rng = np.random.default_rng(3)
    prop = [_rec(a, b) for a, b in rng.uniform(1, 2, (6, 2))]
    base = [_rec(a, b) for a, b in rng.uniform(3, 5, (6, 2))]
    abl = [_rec(1.0, 1.0), _rec(1.1, 2.0, lost2=True), _rec(0.0, 0.0, diverged=True)] + [
        _rec(a, b) for a, b in rng.uniform(1, 3, (3, 2))]
    records = {"proposed": prop, "baseline": base, "ablation": abl}
    stats = sd.statistics(list(records), [5, 6, 7, 8, 9, 10], records, 2, 5)
    s = stats["summary"]["ablation"]
    assert (s["joint1"]["n_valid"], s["joint1"]["n_diverged"]) == (5, 1)
    assert (s["joint2"]["n_valid"], s["joint2"]["n_tracking_lost"], s["joint2"]["n_diverged"]) == (4, 1, 1)
    kept = [r["truth"]["joint2"]["mean_abs_e"] for k, r in enumerate(abl) if k not in (1, 2)]
    assert s["joint2"]["truth"]["mean_abs_e"] == st.t_interval(kept)
    assert s["joint2"]["sensors"]["mean_abs_e"]["mean"] == pytest.approx(2 * np.mean(kept))
    # comparisons: proposed vs baseline (the paper's direction), then every other run vs proposed
    pairs = {(c["method"], c["versus"]) for c in stats["comparisons"]}
    assert pairs == {("proposed", "baseline"), ("ablation", "proposed")}
    c = next(c for c in stats["comparisons"] if c["method"] == "ablation" and c["joint"] == "joint2"
             and c["key"] == "mean_abs_e" and c["source"] == "truth")
    a2, p2 = ([r["truth"]["joint2"]["mean_abs_e"] for r in recs] for recs in (abl, prop))
    want = [None if k in (1, 2) else (a2[k] - p2[k]) / p2[k] for k in range(6)]
    assert c["per_seed"] == pytest.approx(want) and c["n_pairs_valid"] == 4
    # Holm over every test of the family
    ps = [x["wilcoxon_p"] for x in stats["comparisons"]]
    assert [x["holm_p"] for x in stats["comparisons"]] == st.holm(ps)
    assert all(x["significant"] == (x["holm_p"] < st.ALPHA) for x in stats["comparisons"])
    assert stats["per_seed"]["ablation"]["status"]["joint2"] == [None, "tracking lost", "diverged", None, None, None]


def test_problem_lines_name_the_runs_that_lost_tracking():
    records = {"proposed": [_rec(1, 1)] * 3, "ablation": [_rec(1, 1), _rec(1, 1, lost2=True),
                                                          _rec(1, 1, diverged=True)]}
    lines = sd.problem_lines(list(records), [1, 2, 3], records)
    assert lines == ["ablation lost tracking on 1 of 3 seeds (2) (seed 2: joint 2: max |e| 9 rad > reference "
                     "amplitude 0.8 rad)",
                     "ablation diverged on 1 of the 2 seeds after the first (3; seed 3: at t = 1.5 s, joint 1, test)"]
    one = {"ablation": [_rec(1, 1, lost2=True)]}
    assert sd.problem_lines(["ablation"], [1], one) == [
        "ablation lost tracking (joint 2: max |e| 9 rad > reference amplitude 0.8 rad)"]
    assert sd.problem_lines(["proposed"], [1, 2, 3], records) == []


@pytest.mark.parametrize("method", ["proposed", "baseline"])
def test_reseeded_is_the_scenario_of_that_seed(method):
    spec = reference()
    gains = (0.3, 0.6) if method == "baseline" else None
    a = reseeded(make_scenario(spec, method, 20.0, (), None, gains), 4)
    b = make_scenario(spec, method, 20.0, (), 4, gains)
    assert a.seed == 4 and a.pulses == b.pulses
    assert a.pulses != make_scenario(spec, method, 20.0, (), None, gains).pulses
    for f in ("pulse_table", "pulse_index", "ctrl_params", "plant_params", "x0", "ref_params"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f
    assert (a.noise is None) == (b.noise is None) and a.baseline_gains == b.baseline_gains


def test_seed_list_is_the_specs_seed_and_the_next():
    assert sd.seed_list(7, 3) == [7, 8, 9] and sd.seed_list(1, 1) == [1]
    assert math.isclose(st.ALPHA, 0.05)


def test_run_seeds_records_a_divergence_on_one_seed_and_runs_the_others():
    """A run that diverges on one seed is recorded as such on that seed only (and named on stderr); the
    others are the runs of their seeds."""
    from mrm_codegen.simulate.divergence import Divergence, SimulationDiverged
    from mrm_codegen.simulate.runs import run_scenario

    def run(s, *args):
        if s.seed == 3:
            raise SimulationDiverged(Divergence("proposed", 0.01, 2, "a test"))
        return run_scenario(s, *args)

    scen = make_scenario(reference(), "proposed", 0.05)
    out = sd.run_seeds({"proposed": scen}, {"proposed": "double"}, [2, 3], 4, True, run=run)
    assert out["proposed"][3]["diverged"] == {"t_s": 0.01, "joint": 2, "reason": "a test"}
    assert set(out["proposed"][3]["status"].values()) == {"diverged"}
    assert out["proposed"][2]["diverged"] is None and set(out["proposed"][2]["status"].values()) == {None}
    lines = sd.problem_lines(["proposed"], [1, 2, 3], {"proposed": [out["proposed"][2]] * 2 + [out["proposed"][3]]})
    assert lines == ["proposed diverged on 1 of the 2 seeds after the first (3; seed 3: at t = 0.01 s, joint 2, "
                     "a test)"]
