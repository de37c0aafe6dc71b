"""The Fig. 15 analogue made readable: the critic weights' change relative to ‖ŵ_c(0)‖ and the excitation of their
regressor (the smallest eigenvalue of the windowed Gram matrix, docs/conditions.md §3), beside the same run with
ŵ_c(0) = 0 (absolute weights: there is no ‖ŵ_c(0)‖ to divide by). Per joint two rows (weights, excitation);
collision pulses shaded as in the other figures (:mod:`mrm_codegen.simulate.figures`)."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.lines import Line2D

from mrm_codegen.simulate.figures import _collision_handles, _collisions, _finish, envelope
from mrm_codegen.simulate.log import SimulationLog

LAMBDA_MIN = "tab:olive"  #: not one of the weights' colours (tab:blue … tab:purple)


def _weights(ax, log: SimulationLog, j: int, W: np.ndarray, relative: bool) -> str:
    w0 = W[0]
    n0 = float(np.sqrt(np.sum(w0 * w0)))
    scale = n0 if relative and n0 > 0 else 1.0
    _collisions(ax, log, j)
    for k in range(W.shape[1]):
        ax.plot(*envelope(log.t, (W[:, k] - w0[k]) / scale), lw=0.7, label=f"ŵ_c{k}")
    d = np.sqrt(np.sum((W - w0) ** 2, axis=1)) / scale
    ax.plot(*envelope(log.t, d), lw=1.1, color="k", label="‖ŵ_c − ŵ_c(0)‖")
    ax.grid(alpha=0.3)
    ax.set_xlim(log.t[0], log.t[-1])
    if relative and n0 > 0:
        ax.set_ylabel("Δŵ_c / ‖ŵ_c(0)‖")
        return f"‖ŵ_c(0)‖ = {n0:.3g}"
    ax.set_ylabel("Δŵ_c (absolute)")
    return "absolute weights" if n0 == 0 else f"‖ŵ_c(0)‖ = {n0:.3g}, absolute"


def _excitation(ax, log: SimulationLog, j: int, jl) -> None:
    _collisions(ax, log, j)
    if len(jl.pe_t):
        res = jl.summary["windowed_resolution"]  # 64·eps·N_c·max λ_max (simulate/learning.py)
        floor = 1e-2 * res if res > 0 else 1e-300
        ax.semilogy(jl.pe_t, np.maximum(jl.pe_min, floor), lw=0.8, color=LAMBDA_MIN)
        ax.semilogy(jl.pe_t, np.maximum(jl.pe_max, floor), lw=0.8, ls="--", color="tab:gray")
        ax.axhline(res, color="tab:red", lw=0.7, ls=":")
    ax.set_ylabel("Gram eigenvalue")
    ax.grid(alpha=0.3, which="both")
    ax.set_xlim(log.t[0], log.t[-1])


def learning_figure(path: Path, log: SimulationLog, joints: list, zero_log: SimulationLog | None,
                    zero_joints: list | None, window: float) -> None:
    n = len(joints)
    cols = 1 if zero_log is None else 2
    fig, axes = plt.subplots(2 * n, cols, figsize=(8 if cols == 1 else 12, 4.4 * n + 0.6), squeeze=False,
                             gridspec_kw={"height_ratios": [1.6, 1.0] * n}, layout="constrained")
    runs = [(log, joints, True, "spec's ŵ_c(0)")]
    if zero_log is not None and zero_joints is not None:
        runs.append((zero_log, zero_joints, False, "run with ŵ_c(0) = 0"))
    for c, (lg, jls, relative, tag) in enumerate(runs):
        for j, jl in enumerate(jls):
            wax, eax = axes[2 * j, c], axes[2 * j + 1, c]
            note = _weights(wax, lg, j, jl.weights, relative)
            wax.set_title(f"({chr(97 + j)}) Joint {j + 1}, {tag} ({note})", fontsize=9, pad=9)
            _excitation(eax, lg, j, jl)
            eax.set_title(f"excitation of the critic regressor (Gram matrix of windows of {window:g} s)", fontsize=8)
        axes[-1, c].set_xlabel("t [s]")
    handles = [h for h in axes[0, 0].get_lines() if not h.get_label().startswith("_")]
    handles += [Line2D([], [], color=LAMBDA_MIN, lw=0.8, label="λ_min of the windowed Gram matrix of ψ/(ψᵀψ+1)"),
                Line2D([], [], color="tab:gray", lw=0.8, ls="--", label="λ_max"),
                Line2D([], [], color="tab:red", lw=0.7, ls=":",
                       label="float64 resolution 64·eps·N_c·λ_max (below: drawn at 1 % of it)")]
    _finish(fig, path, "Fig. 15 analogue: critic weights ŵ_ic relative to ŵ_c(0), and their excitation",
            handles + _collision_handles(log))
