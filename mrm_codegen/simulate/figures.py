"""PNG figures analogous to the paper's Figs. 5–15 (matplotlib, Agg backend): (a) joint 1, (b) joint 2."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mrm_codegen.simulate.log import SimulationLog  # noqa: E402

Series = Callable[[SimulationLog, int], list[tuple[np.ndarray, str]]]


def _figure(path: Path, title: str, log: SimulationLog, series: Series, ylabel: str) -> None:
    n = log.q.shape[1]
    fig, axes = plt.subplots(n, 1, figsize=(8, 2.6 * n), sharex=True, squeeze=False)
    for j in range(n):
        ax = axes[j, 0]
        for t0, dur, joint, _ in log.collisions:
            ax.axvspan(t0, t0 + dur, color="tab:red", alpha=0.25 if joint == j else 0.08, lw=0)
        for y, label in series(log, j):
            ax.plot(log.t, y, lw=0.7, label=label)
        ax.set_ylabel(ylabel)
        ax.set_title(f"({chr(97 + j)}) Joint {j + 1}", fontsize=9)
        ax.grid(alpha=0.3)
        if len(series(log, j)) > 1:
            ax.legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _torque(log: SimulationLog, j: int):
    return [(log.tau_J[:, j], "joint torque sensor τ_J (ground truth)"),
            (log.diag_of("tau_F_hat", j), "estimate τ̂_F (13)")]


def write_figures(out: Path, logs: dict[str, SimulationLog], clean: dict[str, SimulationLog]) -> list[str]:
    """Write the figures that the available runs allow; returns the file names."""
    written: list[str] = []

    def fig(name: str, title: str, log: SimulationLog, series: Series, ylabel: str) -> None:
        _figure(out / name, title, log, series, ylabel)
        written.append(name)

    if "proposed" in clean:
        fig("fig05_torque_estimate_collision_free.png", "Fig. 5 analogue: joint torque estimate, no collisions",
            clean["proposed"], _torque, "τ [Nm]")
    for key, tag in (("baseline", "existing method (B1)"), ("proposed", "proposed method")):
        if key not in logs:
            continue
        lg = logs[key]
        num = {"baseline": (7, 9, 10, 13), "proposed": (8, 11, 12, 14)}[key]
        if key == "proposed":
            fig("fig06_torque_estimate_collisions.png", "Fig. 6 analogue: joint torque estimate with collisions",
                lg, _torque, "τ [Nm]")
        fig(f"fig{num[0]:02d}_tracking_{key}.png", f"Fig. {num[0]} analogue: trajectory tracking, {tag}", lg,
            lambda g, j: [(g.q_d[:, j], "desired q_d"), (g.q[:, j], "actual q")], "q [rad]")
        fig(f"fig{num[1]:02d}_position_error_{key}.png", f"Fig. {num[1]} analogue: position error, {tag}", lg,
            lambda g, j: [(g.e[:, j], "e = q − q_d")], "e [rad]")
        fig(f"fig{num[2]:02d}_velocity_error_{key}.png", f"Fig. {num[2]} analogue: velocity error, {tag}", lg,
            lambda g, j: [(g.edot[:, j], "ė = q̇ − q̇_d")], "ė [rad/s]")
        fig(f"fig{num[3]:02d}_control_torque_{key}.png", f"Fig. {num[3]} analogue: control torque, {tag}", lg,
            lambda g, j: [(1e3 * g.u[:, j], "u")], "u [mNm]")
    if "proposed" in logs:
        nc = sum(1 for s in logs["proposed"].state_names if s.startswith("j1_w_c_"))
        fig("fig15_critic_weights.png", "Fig. 15 analogue: critic weights ŵ_ic, proposed method", logs["proposed"],
            lambda g, j: [(g.state_of(f"w_c_{k}", j), f"ŵ_c{k}") for k in range(nc)], "ŵ_c")
    return written
