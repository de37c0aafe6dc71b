"""One PNG per injected fault: |e| of every joint (faulted and fault-free) with the steady band, and the
command that reached the plant, around the fault's window (matplotlib, Agg)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mrm_codegen.simulate.fault_loop import FaultLog  # noqa: E402
from mrm_codegen.simulate.faults import Fault  # noqa: E402

PRE_S = 0.2  # shown before the fault's start


def fault_figure(path: Path, f: Fault, log: FaultLog, nominal: FaultLog, band: float, excursion: float,
                 recovery_s: float) -> None:
    n = log.e.shape[1]
    lo, hi = f.start - PRE_S, f.end + recovery_s
    w = (log.t >= lo) & (log.t <= hi)
    wn = (nominal.t >= lo) & (nominal.t <= hi)
    fig, axes = plt.subplots(n + 1, 1, figsize=(7.5, 2.0 * (n + 1)), sharex=True, layout="constrained")
    for j in range(n):
        ax = axes[j]
        ax.semilogy(nominal.t[wn], np.abs(nominal.e[wn, j]) + 1e-9, lw=0.7, color="0.6", label="without the fault")
        ax.semilogy(log.t[w], np.abs(log.e[w, j]) + 1e-9, lw=0.8, color="tab:red", label="with the fault")
        ax.axhline(band, ls="--", lw=0.7, color="tab:green", label="steady band (paper)")
        ax.axhline(excursion, ls=":", lw=0.7, color="tab:purple", label="excursion bound")
        ax.set_ylabel(f"joint {j + 1} |e| [rad]")
        ax.axvspan(f.start, f.end, color="tab:orange", alpha=0.25, lw=0)
        ax.grid(alpha=0.3)
    ax = axes[n]
    for j in range(n):
        ax.plot(log.t[w], log.u[w, j], lw=0.8, label=f"u_{j + 1}")
    ax.axvspan(f.start, f.end, color="tab:orange", alpha=0.25, lw=0, label="fault window")
    ax.set_ylabel("u [Nm]")
    ax.set_xlabel("t [s]")
    ax.grid(alpha=0.3)
    ax.set_xlim(lo, hi)
    handles = axes[0].get_legend_handles_labels()[0] + ax.get_legend_handles_labels()[0]
    fig.legend(handles, [h.get_label() for h in handles], loc="outside lower center", ncol=3, fontsize=7,
               frameon=False)
    fig.suptitle(f"{f.name} ({f.kind}), {f.start:g} s + {f.duration:g} s", fontsize=10)
    fig.savefig(path, dpi=110)
    plt.close(fig)
