"""What the figures show: collision windows visible at the full-run scale, legends off the curves, the
estimate-error panel of Figs. 5–6, the tracking zoom, a legend on verify's eigenvalue zoom. Checked on the
matplotlib figures as they are saved."""

from __future__ import annotations

import numpy as np
import pytest
from closed_loop_cases import perturbations, shipped_run
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from mrm_codegen.simulate import figures as sim_figures
from mrm_codegen.simulate import run_closed_loop
from mrm_codegen.simulate.log import SimulationLog
from mrm_codegen.verify import report as verify_report
from mrm_codegen.verify import sampled_loop
from mrm_codegen.verify.model import ControllerModel

# its closed loops run through the compiled loop (run_closed_loop's default): not in the quick tier
pytestmark = pytest.mark.compile

DURATION = 6.0  # the shipped spec's first pulses fall at 2-6 s


def _recording(mp: pytest.MonkeyPatch) -> dict[str, Figure]:
    """Every Figure passed to savefig from now on, by file name."""
    figs: dict[str, Figure] = {}
    original = Figure.savefig

    def record(self, fname, *args, **kwargs):
        figs[str(fname).rsplit("/", 1)[-1]] = self
        return original(self, fname, *args, **kwargs)

    mp.setattr(Figure, "savefig", record)
    return figs


@pytest.fixture(scope="module")
def runs(reference_spec):
    from mrm_codegen.simulate.cli import collision_free

    logs = {"proposed": run_closed_loop(reference_spec, "proposed", DURATION, log_every=4),
            "baseline": run_closed_loop(reference_spec, "baseline", DURATION, baseline_gains=(0.37, 0.6),
                                        log_every=4)}
    clean = {"proposed": run_closed_loop(collision_free(reference_spec), "proposed", DURATION, log_every=4)}
    assert logs["proposed"].collisions, "the test needs a pulse inside the run"
    return logs, clean


@pytest.fixture(scope="module")
def sim_figs(runs, tmp_path_factory):
    logs, clean = runs
    with pytest.MonkeyPatch.context() as mp:
        saved = _recording(mp)
        names = sim_figures.write_figures(tmp_path_factory.mktemp("figs"), logs, clean)
    assert sorted(names) == sorted(saved)
    return saved, logs, clean


def _time_axes(fig: Figure, t_end: float) -> list:
    """Axes whose x range is the whole run (not the zooms)."""
    return [ax for ax in fig.axes if ax.get_xlim()[1] - ax.get_xlim()[0] > 0.5 * t_end]


def _renderer(fig: Figure):
    canvas = FigureCanvasAgg(fig)  # the figure was closed after saving; draw it again to measure it
    canvas.draw()
    return canvas.get_renderer()


def test_collision_windows_are_drawn_visibly_wide_and_marked(sim_figs):
    figs, logs, _ = sim_figs
    log = logs["proposed"]
    t_range = log.t[-1] - log.t[0]
    fig = figs["fig11_position_error_proposed.png"]
    axes = _time_axes(fig, t_range)
    assert len(axes) == 2
    for ax in axes:
        spans = [p for p in ax.patches if p.get_width() > 0]
        assert len(spans) == len(log.collisions)
        for (t0, dur, _, _), p in zip(log.collisions, sorted(spans, key=lambda p: p.get_x()), strict=True):
            assert p.get_width() >= sim_figures.MIN_SPAN_FRACTION * t_range * (1 - 1e-9)
            assert p.get_x() <= t0 and p.get_x() + p.get_width() >= t0 + dur  # covers the true pulse
        marks = [ln for ln in ax.lines if ln.get_marker() == "v"]
        assert sorted(float(m.get_xdata()[0]) for m in marks) == pytest.approx(
            sorted(t0 + d / 2 for t0, d, _, _ in log.collisions), rel=1e-12, abs=1e-12)
    labels = [t.get_text() for lg in fig.legends for t in lg.get_texts()]
    assert any("collision on this joint" in s for s in labels)


@pytest.mark.parametrize("name", ["fig06_torque_estimate_collisions.png", "fig08_tracking_proposed.png",
                                  "fig11_position_error_proposed.png", "fig15_critic_weights.png"])
def test_legends_sit_off_the_axes(sim_figs, name):
    figs, _, _ = sim_figs
    fig = figs[name]
    renderer = _renderer(fig)
    assert all(ax.get_legend() is None for ax in fig.axes)
    assert len(fig.legends) == 1
    legend = fig.legends[0].get_window_extent(renderer)
    for ax in fig.axes:
        assert not legend.overlaps(ax.get_window_extent(renderer)), name


@pytest.mark.parametrize("name,key", [("fig05_torque_estimate_collision_free.png", "clean"),
                                      ("fig06_torque_estimate_collisions.png", "logs")])
def test_torque_figures_have_an_estimate_error_panel(sim_figs, name, key):
    figs, logs, clean = sim_figs
    log = (clean if key == "clean" else logs)["proposed"]
    fig = figs[name]
    assert len(fig.axes) == 4  # per joint: estimate and sensor, then the error
    for j in range(2):
        err_line = next(ln for ln in fig.axes[2 * j + 1].lines if "error" in ln.get_label())
        expected = log.diag_of("tau_F_hat", j) - log.tau_J[:, j]
        t_drawn, expected_drawn = sim_figures.envelope(log.t, expected)  # the full-run curves are envelopes
        np.testing.assert_array_equal(err_line.get_xdata(), t_drawn)
        np.testing.assert_array_equal(err_line.get_ydata(), expected_drawn)


def test_tracking_figure_zooms_where_the_error_is_largest(sim_figs):
    figs, logs, _ = sim_figs
    log = logs["proposed"]
    fig = figs["fig08_tracking_proposed.png"]
    zooms = [ax for ax in fig.axes if ax not in _time_axes(fig, log.t[-1])]
    assert len(zooms) == 2
    for j, zax in enumerate(zooms):
        k = int(np.argmax(np.abs(log.e[:, j])))
        lo, hi = zax.get_xlim()
        assert hi - lo == pytest.approx(2 * sim_figures.ZOOM_HALF_WIDTH_S, rel=1e-9)
        assert (lo + hi) / 2 == pytest.approx(log.t[k], abs=1e-9)
        # the zoom's y range is the data's in the window: the two curves are apart at this scale
        y0, y1 = zax.get_ylim()
        assert y1 - y0 < 0.1 * (log.q_d[:, j].max() - log.q_d[:, j].min())


@pytest.mark.parametrize("edit", perturbations(4)[1:], ids=str)
def test_tracking_zoom_separates_the_curves_over_perturbations(edit):
    """The zoom's y range above (< 0.1 of q_d's range) depends on the run; the same run with the parameters a few
    ulp off (tests/closed_loop_cases.py) must meet it too. Measured over 9 cases: at most 0.67 of it (joint 2)."""
    log = shipped_run(duration=DURATION, edit=edit)
    for j in range(2):
        _, _, (y0, y1) = sim_figures.zoom_window(log, j)
        assert y1 - y0 < 0.1 * (log.q_d[:, j].max() - log.q_d[:, j].min())


def test_verify_eigenvalue_zoom_has_a_legend(reference_spec, monkeypatch, tmp_path):
    _, loop = sampled_loop.loop_conditions(ControllerModel(reference_spec))
    saved = _recording(monkeypatch)
    verify_report.write_figures(tmp_path, None, loop)
    fig = saved["loop_eigenvalues.png"]
    zoom = next(ax for ax in fig.axes if "zoom" in ax.get_title())
    legend = zoom.get_legend()
    assert legend is not None
    labels = [t.get_text() for t in legend.get_texts()]
    assert {"joint 1", "joint 2"} <= set(labels)


def test_envelope_keeps_every_extreme_in_time_order():
    """The full-run curves are drawn as a min/max envelope: per bin the drawn points include the bin's minimum
    and maximum sample (so every peak, e.g. a collision spike of one sample, is drawn), the times stay
    increasing, and a non-finite stretch is kept whole (the line breaks where the run diverged)."""
    rng = np.random.default_rng(3)
    t = np.arange(80_000) * 1e-3
    y = np.cumsum(rng.normal(size=t.size)) * 1e-3
    y[12_345] = 5.0  # a one-sample spike
    y[70_000:70_010] = np.nan
    te, ye = sim_figures.envelope(t, y, bins=500)
    assert te.size < 0.05 * t.size
    assert np.all(np.diff(te) > 0)
    assert 5.0 in ye
    edges = np.linspace(0, t.size, 501).astype(int)
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        seg, drawn = y[a:b], ye[(te >= t[a]) & (te <= t[b - 1])]
        if np.isfinite(seg).all():
            assert drawn.min() == seg.min() and drawn.max() == seg.max()
        else:
            assert drawn.size == seg.size
    short_t, short_y = sim_figures.envelope(t[:900], y[:900], bins=500)
    assert short_t.size == 900


def _hand_log(n: int, collisions: list[tuple[float, float, int, float]]) -> SimulationLog:
    """A log of ``n`` joints built by hand (2 s at 1 kHz): only what the full-run figures read."""
    t = np.arange(2000) * 1e-3
    z = np.zeros((t.size, n))
    q_d = np.sin(np.outer(t, np.arange(1, n + 1)))
    return SimulationLog(t=t, u=z, diag=np.zeros((t.size, 0)), diag_names=[], state=np.zeros((t.size, 0)),
                         state_names=[], q=q_d + 1e-3 * np.cos(np.outer(t, np.arange(1, n + 1))), qd=z, qdd=z,
                         tau_J=z, d_c=z, tau_ext=z, q_d=q_d, qd_d=z, collisions=collisions)


def _legend_and_panels(log: SimulationLog, tmp_path, monkeypatch) -> tuple[dict[str, tuple], list]:
    saved = _recording(monkeypatch)
    sim_figures._figure(tmp_path / "e.png", "e", log, lambda lg, j: [(lg.e[:, j], "e")], "e [rad]")
    fig = saved["e.png"]
    patches = {t.get_text(): tuple(h.get_facecolor()[:3]) for lg in fig.legends
               for t, h in zip(lg.get_texts(), lg.legend_handles, strict=True) if hasattr(h, "get_facecolor")}
    return patches, _time_axes(fig, float(log.t[-1]))


def test_legend_names_the_colliding_joint_with_more_than_two_joints(tmp_path, monkeypatch):
    """With three joints "the other joint" names none: one legend entry per colliding joint, and every shaded
    pulse in every panel has the colour of the entry naming the joint it hit."""
    pulses = [(0.3, 0.05, 0, 0.2), (0.9, 0.05, 2, 0.3), (1.5, 0.05, 2, 0.4)]  # on joints 1 and 3, none on 2
    log = _hand_log(3, pulses)
    legend, panels = _legend_and_panels(log, tmp_path, monkeypatch)
    labels = list(legend)
    assert not any("other joint" in s for s in labels), labels
    named = {k: next(c for s, c in legend.items() if s.startswith(f"collision on joint {k}")) for k in (1, 3)}
    assert not any(s.startswith("collision on joint 2") for s in labels)  # joint 2 had no pulse
    assert len(panels) == 3
    for ax in panels:
        spans = sorted((p for p in ax.patches if p.get_width() > 0), key=lambda p: p.get_x())
        assert len(spans) == len(pulses)
        for p, (_, _, joint, _) in zip(spans, pulses, strict=True):
            assert tuple(p.get_facecolor()[:3]) == pytest.approx(named[joint + 1], abs=1e-12)


def test_legend_of_two_joints_keeps_this_and_the_other_joint(tmp_path, monkeypatch):
    legend, _ = _legend_and_panels(_hand_log(2, [(0.3, 0.05, 0, 0.2), (0.9, 0.05, 1, 0.3)]), tmp_path, monkeypatch)
    assert any(s.startswith("collision on this joint") for s in legend)
    assert "collision on the other joint" in legend
