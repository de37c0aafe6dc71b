"""PNG figures analogous to the paper's Figs. 5–15 (matplotlib, Agg backend): (a) joint 1, (b) joint 2.

Readability at the 80-s scale: the 20–80 ms collision pulses are shaded at least
:data:`MIN_SPAN_FRACTION` of the time axis wide and marked by a triangle on the top edge (legend entries
say so); the legend sits below the axes, never on the curves; Figs. 5–6 add a panel with the estimate
error τ̂_F − τ_J; the tracking figures add a zoom where desired and actual positions would overlap.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from mrm_codegen.progress import stage  # noqa: E402
from mrm_codegen.simulate.log import SimulationLog  # noqa: E402

Series = Callable[[SimulationLog, int], list[tuple[np.ndarray, str]]]

#: a pulse is shaded at least this fraction of the time axis wide (0.32 s at 80 s; pulses last 20–80 ms)
MIN_SPAN_FRACTION = 0.004
#: half-width [s] of the tracking zoom, centred on the largest |e| of the joint
ZOOM_HALF_WIDTH_S = 0.15
OWN, OTHER = "tab:red", "tab:pink"
#: with more than two joints "the other joint" names no joint: each colliding joint has its own colour (a
#: qualitative map apart from the curves' default cycle), darker in that joint's own panel
JOINT_COLOURS = matplotlib.colormaps["Dark2"].colors
#: a full-run curve longer than this is drawn as its min/max envelope over this many time bins (about 2.3 bins
#: per pixel of the 880-px-wide figure): the picture keeps every peak, and drawing 7 joints × 80,000 samples no
#: longer dominates ``simulate`` (issue 12: a 7-joint run spent 25 s in savefig)
ENVELOPE_BINS = 2000


def _collisions(ax, log: SimulationLog, j: int, span: tuple[float, float] | None = None) -> None:
    """Shade every pulse (drawn at least MIN_SPAN_FRACTION of ``span`` wide, the axis' time range) and mark
    it on the top edge; the joint's own pulses darker."""
    t_lo, t_hi = span if span is not None else (float(log.t[0]), float(log.t[-1]))
    min_w = MIN_SPAN_FRACTION * max(t_hi - t_lo, 1e-9)
    n = log.q.shape[1]
    for t0, dur, joint, _ in log.collisions:
        own = joint == j
        mid, half = t0 + dur / 2, max(dur, min_w) / 2
        if mid + half < t_lo or mid - half > t_hi:
            continue
        colour = _pulse_colour(n, joint, own)
        ax.axvspan(mid - half, mid + half, color=colour, alpha=0.3 if own else 0.15, lw=0, zorder=0)
        ax.plot([mid], [1.0], marker="v", ms=6 if own else 4, color=colour,
                transform=ax.get_xaxis_transform(), clip_on=False, zorder=5)


def _pulse_colour(n: int, joint: int, own: bool) -> Any:
    """Two joints: own / other pulse (the paper's pair of panels); more: the colliding joint's colour."""
    if n <= 2:
        return OWN if own else OTHER
    return JOINT_COLOURS[joint % len(JOINT_COLOURS)]


def _collision_handles(log: SimulationLog) -> list:
    """The legend's collision entries: with two joints "this joint" and "the other joint" (each panel has
    exactly one other); with more, one entry per colliding joint, named by its number."""
    if not log.collisions:
        return []
    shown = f"shaded ≥ {MIN_SPAN_FRACTION * (log.t[-1] - log.t[0]):.2g} s wide"
    n = log.q.shape[1]
    if n <= 2:
        return [Patch(color=OWN, alpha=0.5, label=f"collision on this joint (▼, {shown})"),
                Patch(color=OTHER, alpha=0.4, label="collision on the other joint")]
    joints = sorted({int(joint) for _, _, joint, _ in log.collisions})
    return [Patch(color=_pulse_colour(n, k, True), alpha=0.5,
                  label=f"collision on joint {k + 1}" + (f" (▼, {shown}; darker in its own panel)" if i == 0 else ""))
            for i, k in enumerate(joints)]


def envelope(t: np.ndarray, y: np.ndarray, bins: int = ENVELOPE_BINS) -> tuple[np.ndarray, np.ndarray]:
    """(t, y) reduced to the minimum and the maximum of each of ``bins`` equal runs of samples, each at its own
    time and in time order, so the drawn curve reaches every extreme of the original; short series unchanged."""
    if len(y) <= 2 * bins:
        return t, y
    edges = np.linspace(0, len(y), bins + 1).astype(int)
    keep = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        seg = y[a:b]
        if not np.isfinite(seg).all():  # a diverging stretch: kept whole, so the line breaks where it did
            keep += range(a, b)
            continue
        keep += sorted({a + int(np.argmin(seg)), a + int(np.argmax(seg))})
    idx = np.asarray(keep)
    return t[idx], y[idx]


def _plot(ax, log: SimulationLog, j: int, series: list[tuple[np.ndarray, str]], ylabel: str) -> list:
    _collisions(ax, log, j)
    handles = [ax.plot(*envelope(log.t, y), lw=0.7, label=label)[0] for y, label in series]
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.set_xlim(log.t[0], log.t[-1])
    return handles


def _finish(fig, path: Path, title: str, handles: list) -> None:
    if handles:  # below the axes: a legend inside would sit on the curves somewhere along 80 s
        fig.legend(handles, [h.get_label() for h in handles], loc="outside lower center",
                   ncol=min(len(handles), 3), fontsize=7, frameon=False)
    fig.suptitle(title, fontsize=10)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _figure(path: Path, title: str, log: SimulationLog, series: Series, ylabel: str) -> None:
    n = log.q.shape[1]
    fig, axes = plt.subplots(n, 1, figsize=(8, 2.6 * n + 0.4), sharex=True, squeeze=False,
                             layout="constrained")
    handles: list = []
    for j in range(n):
        ax = axes[j, 0]
        h = _plot(ax, log, j, series(log, j), ylabel)
        ax.set_title(f"({chr(97 + j)}) Joint {j + 1}", fontsize=9, pad=9)
        handles = handles or h
    axes[-1, 0].set_xlabel("t [s]")
    _finish(fig, path, title, handles + _collision_handles(log))


def _torque_figure(path: Path, title: str, log: SimulationLog) -> None:
    """Estimate and sensor per joint, and below each the estimate error τ̂_F − τ_J (the figures' claim is
    their agreement, which two overlapping noisy curves do not show)."""
    n = log.q.shape[1]
    fig, axes = plt.subplots(2 * n, 1, figsize=(8, 3.6 * n + 0.4), sharex=True, squeeze=False,
                             gridspec_kw={"height_ratios": [2.2, 1.0] * n}, layout="constrained")
    handles: list = []
    for j in range(n):
        ax, err_ax = axes[2 * j, 0], axes[2 * j + 1, 0]
        est = log.diag_of("tau_F_hat", j)
        h = _plot(ax, log, j, [(log.tau_J[:, j], "joint torque sensor τ_J (ground truth)"),
                               (est, "estimate τ̂_F (13)")], "τ [Nm]")
        h[0].set_zorder(3)  # the sensor on top: the quantised estimate's noise would hide it
        ax.set_title(f"({chr(97 + j)}) Joint {j + 1}", fontsize=9, pad=9)
        h += _plot(err_ax, log, j, [(est - log.tau_J[:, j], "estimate error τ̂_F − τ_J")], "error [Nm]")
        err_ax.lines[-1].set_color("tab:green")
        h[-1].set_color("tab:green")
        handles = handles or h
    axes[-1, 0].set_xlabel("t [s]")
    _finish(fig, path, title, handles + _collision_handles(log))


def zoom_window(log: SimulationLog, j: int) -> tuple[int, tuple[float, float], tuple[float, float] | None]:
    """The tracking figure's zoom of joint j: (sample of the largest |e|, x limits ±ZOOM_HALF_WIDTH_S around it,
    y limits: the range of q_d and q in the window padded by 10 %, None when nothing there is finite)."""
    k = int(np.nanargmax(np.abs(log.e[:, j]))) if np.isfinite(log.e[:, j]).any() else 0
    lo, hi = log.t[k] - ZOOM_HALF_WIDTH_S, log.t[k] + ZOOM_HALF_WIDTH_S
    w = (log.t >= lo) & (log.t <= hi)
    ys = np.concatenate([log.q_d[w, j], log.q[w, j]])
    ys = ys[np.isfinite(ys)]
    if not ys.size:
        return k, (lo, hi), None
    pad = 0.1 * max(float(ys.max() - ys.min()), 1e-9)
    return k, (lo, hi), (float(ys.min() - pad), float(ys.max() + pad))


def _tracking_figure(path: Path, title: str, log: SimulationLog) -> None:
    """Desired and actual position over the run, and a zoom around the largest |e| of each joint: at the
    80-s scale the two curves are one line."""
    n = log.q.shape[1]
    fig, axes = plt.subplots(n, 2, figsize=(10, 2.6 * n + 0.4), squeeze=False,
                             gridspec_kw={"width_ratios": [3.0, 1.0]}, layout="constrained")
    handles: list = []
    for j in range(n):
        ax, zax = axes[j, 0], axes[j, 1]
        series = [(log.q_d[:, j], "desired q_d"), (log.q[:, j], "actual q")]
        h = _plot(ax, log, j, series, "q [rad]")
        ax.lines[-1].set_linestyle("--")
        h[-1].set_linestyle("--")
        ax.set_title(f"({chr(97 + j)}) Joint {j + 1}", fontsize=9, pad=9)
        k, (lo, hi), ylim = zoom_window(log, j)
        w = (log.t >= lo) & (log.t <= hi)
        _collisions(zax, log, j, (lo, hi))
        zax.plot(log.t[w], log.q_d[w, j], lw=1.0)
        zax.plot(log.t[w], log.q[w, j], lw=1.0, ls="--")
        zax.set_xlim(lo, hi)
        if ylim is not None:
            zax.set_ylim(*ylim)
        zax.grid(alpha=0.3)
        zax.set_title(f"zoom at the largest |e| ({abs(log.e[k, j]):.2g} rad)", fontsize=8, pad=9)
        zax.tick_params(labelsize=7)
        for edge in (lo, hi):
            ax.axvline(edge, color="k", lw=0.6, ls=":")
        handles = handles or h
    axes[-1, 0].set_xlabel("t [s]")
    axes[-1, 1].set_xlabel("t [s]")
    zoom = Line2D([], [], color="k", lw=0.6, ls=":", label=f"zoom window (±{ZOOM_HALF_WIDTH_S:g} s)")
    _finish(fig, path, title, handles + [zoom] + _collision_handles(log))


def figure_plan(logs: dict[str, SimulationLog], clean: dict[str, SimulationLog],
                learning: Any = None) -> list[tuple[str, Callable]]:
    """(file name, draw(path)) of every figure the available runs allow, in the paper's order; ``learning``
    (:class:`mrm_codegen.simulate.learning.Learning`, when given) draws the Fig. 15 analogue."""
    plan: list[tuple[str, Callable]] = []

    def fig(name: str, title: str, log: SimulationLog, series: Series, ylabel: str) -> None:
        plan.append((name, lambda p: _figure(p, title, log, series, ylabel)))

    if "proposed" in clean:
        lg0 = clean["proposed"]
        plan.append(("fig05_torque_estimate_collision_free.png", lambda p: _torque_figure(
            p, "Fig. 5 analogue: joint torque estimate, no collisions", lg0)))
    for key, tag in (("baseline", "existing method (B1)"), ("proposed", "proposed method")):
        if key not in logs:
            continue
        lg = logs[key]
        num = {"baseline": (7, 9, 10, 13), "proposed": (8, 11, 12, 14)}[key]
        if key == "proposed":
            plan.append(("fig06_torque_estimate_collisions.png", lambda p, lg=lg: _torque_figure(
                p, "Fig. 6 analogue: joint torque estimate with collisions", lg)))
        plan.append((f"fig{num[0]:02d}_tracking_{key}.png", lambda p, lg=lg, n0=num[0], tag=tag: _tracking_figure(
            p, f"Fig. {n0} analogue: trajectory tracking, {tag}", lg)))
        fig(f"fig{num[1]:02d}_position_error_{key}.png", f"Fig. {num[1]} analogue: position error, {tag}", lg,
            lambda g, j: [(g.e[:, j], "e = q − q_d (plant truth)")], "e [rad]")
        fig(f"fig{num[2]:02d}_velocity_error_{key}.png", f"Fig. {num[2]} analogue: velocity error, {tag}", lg,
            lambda g, j: [(g.edot[:, j], "ė = q̇ − q̇_d (plant truth)")], "ė [rad/s]")
        fig(f"fig{num[3]:02d}_control_torque_{key}.png", f"Fig. {num[3]} analogue: control torque, {tag}", lg,
            lambda g, j: [(1e3 * g.u[:, j], "u (applied motor torque)")], "u [mNm]")
    if "proposed" in logs and learning is not None:
        plan.append(("fig15_critic_weights.png", learning.draw))
    elif "proposed" in logs:
        nc = sum(1 for s in logs["proposed"].state_names if s.startswith("j1_w_c_"))
        fig("fig15_critic_weights.png", "Fig. 15 analogue: critic weights ŵ_ic, proposed method", logs["proposed"],
            lambda g, j: [(g.state_of(f"w_c_{k}", j), f"ŵ_c{k}") for k in range(nc)], "ŵ_c")
    return plan


def write_figures(out: Path, logs: dict[str, SimulationLog], clean: dict[str, SimulationLog],
                  quiet: bool = True, learning: Any = None) -> list[str]:
    """Write the figures that the available runs allow; returns the file names."""
    plan = figure_plan(logs, clean, learning)
    with stage("figures", len(plan), quiet, unit="figure") as bar:
        for name, draw in plan:
            draw(out / name)
            bar.update(1)
    return [name for name, _ in plan]
