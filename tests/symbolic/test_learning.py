"""Critic learning made visible (simulate/learning.py, simulate/learning_figure.py): the drift numbers against an
independent recomputation from the log, the Gram eigenvalues against LAPACK on a regressor of known spectrum and
on the run (with verify's own evaluation of ∇σ_c from the step IR), the Fig. 15 analogue's panels, table2.md's
section, and the zero-initialised run."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure

from mrm_codegen.backends.jacobi import symmetric_eigenvalues
from mrm_codegen.simulate import figures as sim_figures
from mrm_codegen.simulate import learning, run_closed_loop
from mrm_codegen.symbolic.parameters import param_values
from mrm_codegen.verify import trajectory
from mrm_codegen.verify.model import ControllerModel

# its closed loops run through the compiled loop (run_closed_loop's default): not in the quick tier
pytestmark = pytest.mark.compile

DURATION = 6.0  # the shipped spec's first pulses fall at 2-6 s; three 2-s PE windows and more


@pytest.fixture(scope="module")
def runs(reference_spec):
    log = run_closed_loop(reference_spec, "proposed", DURATION, log_every=4)
    assert log.collisions, "the test needs a pulse inside the run"
    return log, learning.for_simulate(reference_spec, DURATION, log)


def _weights(log, j: int) -> np.ndarray:
    cols = [k for k, name in enumerate(log.state_names) if name.startswith(f"j{j + 1}_w_c_")]
    return log.state[:, cols]


def test_drift_numbers_match_an_independent_recomputation_from_the_log(runs, reference_spec):
    log, learn = runs
    summary = learn.summary()
    names = [n for n in ControllerModel(reference_spec).param_by_name]
    params = dict(zip(names, param_values(reference_spec), strict=True))
    for j in range(reference_spec.n):
        s = summary["proposed"][f"joint{j + 1}"]
        W = _weights(log, j)
        w0 = [params[f"j{j + 1}_w_c0_{k}"] for k in range(W.shape[1])]
        assert W[0].tolist() == w0 and any(w0)  # the logged start is the spec's game fit
        n0 = float(np.linalg.norm(w0))
        assert s["norm_w_c_start"] == pytest.approx(n0, rel=1e-12)
        assert s["norm_w_c_end"] == pytest.approx(float(np.linalg.norm(W[-1])), rel=1e-12)
        assert s["relative_drift"] == pytest.approx(float(np.linalg.norm(W[-1] - W[0])) / n0, rel=1e-12)
        assert 0 < s["relative_drift"] <= s["max_relative_change"]
        steps = [float(np.linalg.norm(W[k + 1] - W[k])) for k in range(len(W) - 1)]
        inside = [any(t0 <= t <= t0 + d + 1.0 for t0, d, _, _ in log.collisions) for t in log.t[:-1]]
        assert s["path"] == pytest.approx(sum(steps), rel=1e-12)
        assert s["path_share_outside_collisions"] == pytest.approx(
            sum(x for x, i in zip(steps, inside, strict=True) if not i) / sum(steps), rel=1e-12)
        assert s["time_share_outside_collisions"] == pytest.approx(1 - np.mean(inside), rel=1e-12)
        assert s["mean_abs_e"] == pytest.approx(float(np.mean(np.abs(log.q[:, j] - log.q_d[:, j]))), rel=1e-12)


def test_zero_initialised_run_starts_at_zero_and_is_recorded(runs, reference_spec):
    log, learn = runs
    assert learn.zero_log is not None and learn.settings["zero_init_run"]["critic_init"] == "zero"
    z = learn.summary()["proposed_zero_init"]
    for j in range(reference_spec.n):
        W = _weights(learn.zero_log, j)
        assert not W[0].any() and W[-1].any()  # ŵ_c(0) = 0, and the critic learns something
        assert z[f"joint{j + 1}"]["relative_drift"] is None
        assert z[f"joint{j + 1}"]["norm_w_c_end"] == pytest.approx(float(np.linalg.norm(W[-1])), rel=1e-12)
    assert learn.zero_log.collisions == log.collisions  # the same seed and schedule


def test_gram_eigenvalues_of_a_regressor_with_known_spectrum():
    rng = np.random.default_rng(3)
    K, N = 4000, 5
    Qk, _ = np.linalg.qr(rng.normal(size=(K, N)))  # orthonormal columns
    V, _ = np.linalg.qr(rng.normal(size=(N, N)))
    lam = np.array([1e-9, 1e-4, 3e-3, 1e-2, 2e-2])
    n = np.sqrt(K) * Qk @ np.diag(np.sqrt(lam)) @ V.T  # (1/K) Σ n nᵀ = V diag(λ) Vᵀ
    ends, G = learning.window_grams(n, K, K)
    assert ends.tolist() == [K]
    got = symmetric_eigenvalues(G)[0]
    np.testing.assert_allclose(got, lam, rtol=1e-6)
    np.testing.assert_allclose(got, np.linalg.eigvalsh(n.T @ n / K), rtol=0, atol=1e-13 * lam.max())
    ends, G = learning.window_grams(n, K // 2, K // 4)  # windows of half the run, every quarter
    assert ends.tolist() == [K // 2, 3 * K // 4, K]
    np.testing.assert_allclose(G[1], n[K // 4:3 * K // 4].T @ n[K // 4:3 * K // 4] / (K // 2), rtol=1e-12,
                               atol=1e-18)
    assert learning.window_grams(n[:10], 20, 5)[0].size == 0


def test_simulate_gradient_is_verify_s_and_the_run_gram_matches_lapack(runs, reference_spec):
    log, learn = runs
    model = ControllerModel(reference_spec)
    for j in range(reference_spec.n):
        _, psi, m = trajectory._critic_signals(model, log, j)  # ∇σ_c from the step IR (verify's evaluation)
        grad = learning.critic_gradient(reference_spec, j)(log.diag_of("l", j))
        np.testing.assert_allclose(grad * log.diag_of("ldot", j)[:, None], psi, rtol=1e-12,
                                   atol=1e-12 * np.abs(psi).max())
        n = psi / m[:, None]
        lam = np.linalg.eigvalsh(n.T @ n / len(n))
        s = learn.summary()["proposed"][f"joint{j + 1}"]
        assert s["gram_run_lambda_max"] == pytest.approx(lam[-1], rel=1e-9)
        assert abs(s["gram_run_lambda_min"] - lam[0]) < 1e-12 * lam[-1]
        assert s["gram_run_full_rank"] == (s["gram_run_lambda_min"] > s["gram_run_resolution"])
        jl = learn.joints[j]  # the windowed level is verify's β_PE on the same log
        d = trajectory.TrajectoryData(t=log.t)
        cond = trajectory.condition_pe(model, log, d)[j]
        assert s["beta_pe_windowed"] == pytest.approx(cond.details["beta_PE"], rel=1e-6,
                                                          abs=s["windowed_resolution"])
        assert len(jl.pe_t) == len(d.pe_t) and jl.pe_min.shape == d.pe_level[j].shape


def test_fig15_shows_relative_weights_excitation_and_the_zero_initialised_run(runs, tmp_path):
    log, learn = runs
    saved: dict[str, Figure] = {}
    original = Figure.savefig

    def record(self, fname, *args, **kwargs):
        saved[str(fname).rsplit("/", 1)[-1]] = self
        return original(self, fname, *args, **kwargs)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(Figure, "savefig", record)
        plan = dict(sim_figures.figure_plan({"proposed": log}, {}, learn))  # what write_figures draws
        plan["fig15_critic_weights.png"](tmp_path / "fig15_critic_weights.png")
    assert (tmp_path / "fig15_critic_weights.png").stat().st_size > 0
    fig = saved["fig15_critic_weights.png"]
    assert "excitation" in fig.get_suptitle()
    n, nc = 2, _weights(log, 0).shape[1]
    axes = np.array(fig.axes).reshape(2 * n, 2)
    for c in range(2):
        for j in range(n):
            wax, eax = axes[2 * j, c], axes[2 * j + 1, c]
            curves = [ln for ln in wax.lines if ln.get_marker() != "v"]
            assert len(curves) == nc + 1  # every weight and the norm of the change
            assert wax.get_ylabel() == ("Δŵ_c / ‖ŵ_c(0)‖" if c == 0 else "Δŵ_c (absolute)")
            assert eax.get_yscale() == "log" and eax.get_ylabel() == "Gram eigenvalue"
            level = [ln for ln in eax.lines if ln.get_color() == "tab:olive"][0]
            assert np.all(level.get_ydata() > 0)
            for ax in (wax, eax):  # collision pulses shaded like the other figures
                assert len([p for p in ax.patches if p.get_width() > 0]) == len(log.collisions)
    W = _weights(log, 0)
    norm_line = [ln for ln in axes[0, 0].lines if ln.get_label() == "‖ŵ_c − ŵ_c(0)‖"][0]
    dist = np.linalg.norm(W - W[0], axis=1) / np.linalg.norm(W[0])
    assert max(norm_line.get_ydata()) == pytest.approx(dist.max(), rel=1e-12)  # the envelope keeps the extremes
    assert all(ax.get_legend() is None for ax in fig.axes) and len(fig.legends) == 1


def test_table2_section_states_the_metrics_numbers(runs):
    _, learn = runs
    summary = learn.summary()
    text = learning.learning_markdown(summary, DURATION)
    assert "## Critic learning" in text
    for key, label in (("proposed", "proposed"), ("proposed_zero_init", "proposed, ŵ_c(0) = 0")):
        for j, s in summary[key].items():
            row = [ln for ln in text.splitlines() if ln.startswith(f"| {label} | {j[5:]} |")]
            assert len(row) == 1
            assert f"| {s['norm_w_c_end']:.3g} |" in row[0]
            assert f"{s['gram_run_lambda_min']:.3g} / {s['gram_run_lambda_max']:.3g}" in row[0]
    s = summary["proposed"]["joint1"]
    assert f"moves by {100 * s['relative_drift']:.3g} %" in text
    assert f"{100 * s['path_share_outside_collisions']:.3g} % of its path lies outside" in text
