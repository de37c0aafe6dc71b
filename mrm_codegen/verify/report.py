"""``report.json``, ``report.md`` and the figures of ``mrm-codegen verify``, written atomically.

The output folder is staged in a temporary folder next to it and swapped in with renames, so a reader
never sees a half-written report. ``report.json`` lists the files written with it (``files``, sha256), so
that a later run replaces only the tool's own files; nested reports (e.g. ``verify/paper/``) are carried
over (:mod:`mrm_codegen.output`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from mrm_codegen import __version__, output
from mrm_codegen.verify.verdict import Condition, Verdict

GENERATOR = output.VERIFY_NAME
FIGURES = ("b4_b5_bounds.png", "pe_level.png", "loop_eigenvalues.png")


# --------------------------------------------------------------------------------------------------
# figures


def _decimate(t: np.ndarray, y: np.ndarray, n: int = 4000) -> tuple[np.ndarray, np.ndarray]:
    """Keep the minimum of each bucket (the bounds' zeros must stay visible)."""
    if len(t) <= n:
        return t, y
    k = len(t) // n
    m = (len(t) // k) * k
    return t[:m:k], y[:m].reshape(-1, k).min(axis=1)


#: what the committed figures need to be the same bytes on every machine (docs/reproducibility.md): matplotlib's
#: default style (not the user's matplotlibrc) and no "Software" chunk naming matplotlib's version
SAVE = {"dpi": 110, "metadata": {"Software": None}}


def write_figures(folder: Path, traj: Any | None, loop: Any | None) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with plt.style.context("default"):
        return _write_figures(plt, folder, traj, loop)


def _write_figures(plt: Any, folder: Path, traj: Any | None, loop: Any | None) -> list[str]:
    written = []
    if traj is not None and traj.b4:
        fig, axes = plt.subplots(len(traj.b4), 1, figsize=(8, 2.6 * len(traj.b4)), sharex=True, squeeze=False)
        for i, ax in enumerate(axes[:, 0]):
            for series, label in ((traj.b4[i], "(B4) bound on z_ia"), (traj.b5[i], "(B5) bound on z_ip")):
                t, y = _decimate(traj.t, series)
                ax.semilogy(t, np.maximum(y, 1e-300), lw=0.6, label=label)
            ax.set_ylim(1e-30, None)
            ax.set_ylabel(f"joint {i + 1}")
            ax.legend(loc="upper right", fontsize=7)
            ax.grid(True, which="both", lw=0.2)
        axes[-1, 0].set_xlabel("t [s] (bucket minima; 0 drawn at 1e-300)")
        fig.suptitle("(B4)-(B5) as printed, pointwise: the bounds vanish wherever l-dot = 0", fontsize=9)
        fig.tight_layout()
        fig.savefig(folder / FIGURES[0], **SAVE)
        plt.close(fig)
        written.append(FIGURES[0])
    if traj is not None and traj.pe_level and traj.pe_t is not None:
        fig, ax = plt.subplots(figsize=(8, 3))
        for i, lam in enumerate(traj.pe_level):
            ax.plot(traj.pe_t, lam, lw=0.8, label=f"joint {i + 1}")
        ax.set_yscale("symlog", linthresh=1e-18)
        ax.set_xlabel("t [s] (end of the window)")
        ax.set_ylabel("lambda_min(G)")
        ax.set_title("PE level of the critic regressor over sliding windows", fontsize=9)
        ax.legend(fontsize=7)
        ax.grid(True, lw=0.2)
        fig.tight_layout()
        fig.savefig(folder / FIGURES[1], **SAVE)
        plt.close(fig)
        written.append(FIGURES[1])
    if loop is not None:
        fig, axes = plt.subplots(1, 3, figsize=(12, 4))
        # the unit circle by its rational parametrisation (+ − × ÷ only: np.cos/np.sin dispatch by CPU)
        tq = np.linspace(-1.0, 1.0, 201)
        circle_x = np.concatenate([(1 - tq**2) / (1 + tq**2), -(1 - tq**2) / (1 + tq**2)])
        circle_y = np.concatenate([2 * tq / (1 + tq**2), -2 * tq / (1 + tq**2)])
        # one marker per joint, the later ones smaller and open, so coinciding eigenvalues stay visible
        marks = [("x", 7, "tab:blue"), ("o", 5, "tab:orange"), ("+", 9, "tab:green"), ("s", 4, "tab:red")]
        for ax, zoom in ((axes[0], None), (axes[1], 0.03)):
            ax.plot(circle_x, circle_y, "k-", lw=0.5, label="unit circle |z| = 1")
            for i in range(len(loop.blocks)):
                ev = np.array(loop.per_joint[i].mid_eigenvalues(), dtype=complex)
                m, ms, col = marks[i % len(marks)]
                ax.plot(ev.real, ev.imag, m, ms=ms, mfc="none", mec=col, color=col, label=f"joint {i + 1}")
            ax.set_aspect("equal")
            ax.grid(True, lw=0.2)
            if zoom:
                ax.set_xlim(1 - 2 * zoom, 1 + zoom / 2)
                ax.set_ylim(-1.2 * zoom, 1.2 * zoom)
                ax.set_title("zoom near z = 1 (the slowest modes)", fontsize=9)
            else:
                ax.set_title(f"eigenvalues of the linearised loop, T = {loop.loop.T:g} s", fontsize=9)
            ax.legend(fontsize=7, loc="lower left")
        if loop.sweep:
            T, r = np.array(loop.sweep).T
            axes[2].semilogx(T * 1e3, r, "o-", ms=3, lw=0.8)
            axes[2].axhline(1.0, color="k", lw=0.5)
            axes[2].axvline(loop.loop.T * 1e3, color="r", lw=0.5, ls="--", label="spec T")
            axes[2].set_xlabel("T [ms]")
            axes[2].set_ylabel("spectral radius (max over joints)")
            axes[2].set_title("radius vs sampling period (enclosure midpoints)", fontsize=9)
            axes[2].legend(fontsize=7)
            axes[2].grid(True, which="both", lw=0.2)
        fig.tight_layout()
        fig.savefig(folder / FIGURES[2], **SAVE)
        plt.close(fig)
        written.append(FIGURES[2])
    return written


# --------------------------------------------------------------------------------------------------
# JSON and Markdown


def report_json(header: dict[str, Any], conditions: list[Condition], summary: dict[str, Any],
                files: dict[str, str] | None = None) -> str:
    """``files``: the other files of the report (relative path → sha256), its ownership record."""
    doc = {**header, "conditions": [c.to_json() for c in conditions], "summary": summary}
    if files is not None:
        doc["files"] = files
    return json.dumps(_clean(doc), indent=2, ensure_ascii=False, allow_nan=False) + "\n"


def _clean(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else ("inf" if v > 0 else "-inf" if v < 0 else "nan")
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def _fmt(x: float | None) -> str:
    if x is None:
        return "—"
    if not math.isfinite(x):
        return "∞" if x > 0 else "−∞"
    return f"{x:.4g}"


def _fmt_detail(x: float | None) -> str:
    """Detail values: 6 digits, 12 near 1 (spectral radii and ratios must show their distance to 1)."""
    if x is None or not math.isfinite(x):
        return _fmt(x)
    return f"{x:.12g}" if 0.9 < abs(x) < 1.1 else f"{x:.6g}"


def _cell(s: str) -> str:
    return s.replace("|", "\\|").replace("\n", " ")


SECTIONS = (
    ("Theorem 1 (identifier), certified", ("T1a", "T1b")),
    ("Sampled-data loop stability (I3, docs/conditions.md §6)", ("rho",)),
    ("Encoder quantisation through the loop (docs/conditions.md §8)", ("Q[",)),
    ("Game feasibility and Theorem 3 (C4)", ("game", "C4-")),
    ("Theorem 2 (B4)-(B5) as printed and the PE replacement", ("B4", "B5", "PE")),
    ("(48) corrected", ("48",)),
    ("Plant Properties 1-3", ("P1", "P2", "P3")),
)


def report_md(header: dict[str, Any], conditions: list[Condition], summary: dict[str, Any],
              figures: list[str]) -> str:
    spec, gen, sim = header["spec"], header["generated"], header.get("simulation")
    lines = [
        f"# Verification report: spec `{spec['name']}`",
        "",
        f"- spec file `{spec['file']}`, sha256 `{spec['sha256']}`",
        "- generated code: " + (f"`{gen['manifest']}` (sha256 `{gen['manifest_sha256']}`), "
                                f"{len(gen['files'])} files, for this spec" if gen.get("files") is not None else
                                f"not covered ({gen.get('note', 'no manifest')})"),
        "- simulation: " + (sim["description"] if sim else "none"),
        f"- tool: {header['tool']['name']} {header['tool']['version']}",
        "",
        "Verdicts: **PROVED** exact rationals or ball arithmetic over the stated domain (assumptions listed in "
        "`report.json`); **SAMPLED** held at the samples of the named run (evidence, not proof); "
        "**DISPROVED** counterexample or certified violation; **UNKNOWN** undecided. Only PROVED counts as a "
        "pass for a required condition. Margins are signed, >= 0 holds (for strict conditions 0 is the "
        "boundary); their meaning per condition is in the statement.",
        "",
        f"## Summary: {'PASS' if summary['pass'] else 'NOT PASSED'}",
        "",
        f"{summary['required_proved']} of {summary['required']} required conditions PROVED; counts: "
        + ", ".join(f"{k} {v}" for k, v in summary["counts"].items()) + ".",
    ]
    if summary["required_not_proved"]:
        lines += ["", "Required but not proved: " + ", ".join(f"`{c}`" for c in summary["required_not_proved"])
                  + "."]
    lines += ["", "| id | equations | verdict | margin | required | method | what would make it hold |",
              "|---|---|---|---|---|---|---|"]
    for c in conditions:
        lines.append(f"| `{c.id}` | {_cell(', '.join(c.equations))} | **{c.verdict.value}** | {_fmt(c.margin)} | "
                     f"{'yes' if c.required else 'no'} | {_cell(c.method)} | {_cell(c.remedy or '')} |")
    for title, prefixes in SECTIONS:
        group = [c for c in conditions if c.id.startswith(prefixes)]
        if not group:
            continue
        lines += ["", f"## {title}", ""]
        for c in group:
            lines += [f"### `{c.id}`: {c.verdict.value}", "", c.statement, ""]
            lines += [f"- {a}" for a in c.assumptions]
            keys = _key_details(c)
            if keys:
                lines += ["", "| quantity | value |", "|---|---|"]
                lines += [f"| {k} | {_cell(v)} |" for k, v in keys]
            if c.remedy:
                lines += ["", f"What would make it hold: {c.remedy}"]
            lines.append("")
    if figures:
        lines += ["## Figures", ""]
        captions = {FIGURES[0]: "(B4)-(B5) bounds over time", FIGURES[1]: "PE level of the critic regressor",
                    FIGURES[2]: "eigenvalues of the linearised sampled-data loop, and radius vs T"}
        lines += [f"![{captions[f]}](figures/{f})" for f in figures]
    return "\n".join(lines).rstrip() + "\n"


def _key_details(c: Condition) -> list[tuple[str, str]]:
    d = c.details
    out: list[tuple[str, str]] = []
    for k, v in d.items():
        if k in ("eigenvalues", "states", "rows", "lines", "omegas_exact"):
            continue
        if isinstance(v, float):
            out.append((k, _fmt_detail(v)))
        elif isinstance(v, (list, tuple)) and all(isinstance(x, (int, float)) for x in v) and len(v) <= 4:
            out.append((k, "[" + ", ".join(_fmt_detail(float(x)) for x in v) + "]"))
        elif isinstance(v, (str, int, bool)) or v is None:
            out.append((k, str(v)))
        elif isinstance(v, dict) and all(isinstance(x, (int, float)) for x in v.values()):
            out.append((k, ", ".join(f"{a} = {_fmt_detail(float(b))}" for a, b in v.items())))
    for key in ("rows", "lines"):
        for r in d.get(key, []):
            vals = ", ".join(f"{a} = {_fmt_detail(b) if isinstance(b, float) else b}" for a, b in r.items()
                             if a not in ("term", "line"))
            out.append((str(r.get("term", r.get("line"))), vals))
    if "eigenvalues" in d:
        ev = d["eigenvalues"][:4]
        out.append(("largest eigenvalues", "; ".join(f"{re:.6f}{im:+.6f}j" for re, im in ev)))
    return out


# --------------------------------------------------------------------------------------------------
# atomic output


#: the record of what ``verify`` wrote; a report may hold other reports (verify/paper/)
RECORD = output.RECORDS["verify"]


def check_out(out: Path, shown: str) -> None:
    output.check_out(out, shown, RECORD)


def write_report(out: Path, shown: str, header: dict[str, Any], conditions: list[Condition],
                 summary: dict[str, Any], traj: Any | None, loop: Any | None) -> None:
    """Write report.md, the figures, then report.json with the record of both, atomically; nested
    reports (e.g. verify/paper/) are kept."""
    def fill(stage: Path) -> None:
        folder = stage / "figures"
        folder.mkdir()
        figures = write_figures(folder, traj, loop)
        if not figures:
            folder.rmdir()
        (stage / "report.md").write_bytes(report_md(header, conditions, summary, figures).encode("utf-8"))
        files = output.file_record(stage, RECORD)
        (stage / "report.json").write_bytes(report_json(header, conditions, summary, files).encode("utf-8"))

    output.replace_folder(out, shown, RECORD, fill)


def tool_header() -> dict[str, str]:
    return {"name": GENERATOR, "version": __version__}


def verdict_line(conditions: list[Condition]) -> str:
    return ", ".join(f"{v.value} {sum(c.verdict is v for c in conditions)}" for v in Verdict)
