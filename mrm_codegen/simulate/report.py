"""The Table 2 comparison in Markdown: the paper's numbers beside ours (from the plant's truth and from what
the sensors measured), the relative change of the proposed method vs the baseline for both, the ablations,
and the steady state against the paper's bounds with pass/fail. Compare ratios, not absolute values: the
reference plant is this project's, not the paper's (docs/plant.md, docs/baseline.md).

A run that diverged (a ``diverged`` record of the method, or non-finite metrics) or lost tracking (its
largest |e| exceeds the reference amplitude) is marked as such: its numbers are not a performance figure,
and a relative change to it would be a meaningless huge percentage.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from mrm_codegen.simulate.tuning_report import tuning_markdown

#: Table 2 of the paper (mean absolute values; units printed as "1.32e-3/rad", meaning rad)
PAPER_TABLE2: dict[str, dict[str, dict[str, float]]] = {
    "baseline": {"joint1": {"mean_abs_e": 1.32e-3, "mean_abs_edot": 3.95e-4, "mean_abs_u_mNm": 95.65},
                 "joint2": {"mean_abs_e": 1.64e-3, "mean_abs_edot": 6.86e-4, "mean_abs_u_mNm": 64.72}},
    "proposed": {"joint1": {"mean_abs_e": 0.74e-3, "mean_abs_edot": 2.98e-4, "mean_abs_u_mNm": 85.27},
                 "joint2": {"mean_abs_e": 0.80e-3, "mean_abs_edot": 4.20e-4, "mean_abs_u_mNm": 57.36}},
}
#: Section IV text bounds on the steady state (rad, rad/s)
PAPER_STEADY = {"baseline": (4e-3, 2e-3), "proposed": (2e-3, 1e-3)}

#: (key, header, format, measured by the sensors too)
COLUMNS = (("mean_abs_e", "mean \\|e\\| [rad]", "{:.3g}", True),
           ("mean_abs_edot", "mean \\|ė\\| [rad/s]", "{:.3g}", True),
           ("mean_abs_u_mNm", "mean \\|u\\| [mNm]", "{:.2f}", False))
CORE = tuple(c[0] for c in COLUMNS)
LABELS = {"baseline": "existing method, weak reconstruction (B1)",
          "super_twisting": "existing method, strong (B4 super-twisting)", "proposed": "proposed method"}
#: the paper's row each of our methods is compared with: both baselines reconstruct its "existing method"
PAPER_ROW = {"baseline": "baseline", "super_twisting": "baseline", "proposed": "proposed"}
#: the heading of each existing-method reconstruction's relative-change section
VERSUS = {"baseline": "baseline (B1, the weak reconstruction of the existing method)",
          "super_twisting": "the strong existing method (B4 super-twisting)"}
#: the existing-method reconstructions, each with the footnote on what holds by construction of its tuning
REFERENCES = {
    "baseline": "¹ By construction, not a result: the baseline's switching gain k_r is tuned per joint so that its "
                "mean |u| is the Table 2 ratio (95.65/85.27, 64.72/57.36) times the proposed method's on the same "
                "run (docs/baseline.md).",
    "super_twisting": "¹ A result: B4's gains are tuned for its lowest mean |e| at a total variation of u per second "
                      "not above the proposed method's on the same run (docs/baseline.md B4); that budget, "
                      "not mean |u|, holds by construction.",
}
TRUTH, SENSORS = "plant truth", "sensors"
DIVERGED, LOST = "diverged", "tracking lost"


def _finite(v: Any) -> bool:
    return isinstance(v, int | float) and math.isfinite(v)


def _fmt(fmt: str, v: Any) -> str:
    if v is None:
        return "—"
    return fmt.format(v) if _finite(v) else "non-finite"


def run_status(methods: dict[str, Any], checks: dict[str, Any] | None, name: str, joint: str) -> str | None:
    """DIVERGED, LOST or None (a valid performance figure) for one method and joint."""
    rec = methods.get(name) or {}
    if rec.get("diverged"):
        return DIVERGED
    j = rec.get(joint)
    if not isinstance(j, dict) or not all(_finite(j.get(k)) for k in CORE):
        return DIVERGED
    lost = ((checks or {}).get(name) or {}).get("tracking_lost")
    if isinstance(lost, list) and int(joint[5:]) - 1 < len(lost) and lost[int(joint[5:]) - 1]:
        return LOST
    return None


def _status_cell(methods: dict[str, Any], checks: dict[str, Any] | None, name: str, joint: str) -> str:
    status = run_status(methods, checks, name, joint)
    if status == LOST:
        c = (checks or {}).get(name, {})
        i = int(joint[5:]) - 1
        return (f"**{LOST}** (max \\|e\\| {c['max_abs_e'][i]:.3g} rad > reference amplitude "
                f"{c['reference_amplitude'][i]:.3g} rad)")
    rec = methods.get(name) or {}
    when = rec.get("diverged") if isinstance(rec.get("diverged"), dict) else {}
    t = next((when[k] for k in ("t_s", "time_s", "t") if _finite(when.get(k))), None)
    return f"**{DIVERGED}**" + (f" at t = {t:.4g} s" if t is not None else "")


def _marked(methods: dict[str, Any], checks: dict[str, Any] | None, name: str, joint: str, n: int,
            row_so_far: list[str]) -> list[str]:
    """``n`` cells of a run that is not a performance figure: the status once per row, then dashes."""
    said = any(DIVERGED in c or LOST in c for c in row_so_far)
    return ["—"] * n if said else [_status_cell(methods, checks, name, joint)] + ["—"] * (n - 1)


def _rel(new: Any, old: Any) -> str:
    if not (_finite(new) and _finite(old)) or old == 0:
        return "—"
    return f"{100.0 * (new - old) / old:+.1f} %"


def _value(source: dict[str, Any] | None, name: str, joint: str, key: str) -> Any:
    return ((source or {}).get(name) or {}).get(joint, {}).get(key)


def _passes(value: Any, bound: float | None) -> str:
    if bound is None or value is None:
        return "—"
    return "pass" if _finite(value) and value < bound else "**FAIL**"


def table2_markdown(methods: dict[str, dict[str, Any]], measured: dict[str, Any] | None = None,
                    checks: dict[str, Any] | None = None, note: str | None = None,
                    sections: Sequence[str] = (), *, tunings: dict[str, Any] | None = None) -> str:
    """``methods`` and ``checks`` as in metrics.json; ``measured`` the sensor-based metrics
    (:func:`mrm_codegen.simulate.metrics.measured_metrics`) per method, or None; ``note`` a paragraph
    under the title (e.g. which controller precision ran). ``sections``: further Markdown sections (each
    starting with an empty line and its ``## `` title, e.g. :mod:`.report_stats`), in order after the steady
    state and the baselines' tuning and before the list of diverged runs ("" adds nothing); ``tunings`` the
    baselines' tuning records (metrics.json ``settings.baseline``, ``settings.super_twisting``)."""
    joints = sorted({j for m in methods.values() if isinstance(m, dict) for j in m if j.startswith("joint")},
                    key=lambda s: int(s[5:]))
    sources = [(TRUTH, methods)] + ([(SENSORS, measured)] if measured else [])

    def heads(cols=COLUMNS, paper: bool = True) -> list[str]:
        out = []
        for _, h, _, both in cols:
            out += ([f"{h} paper"] if paper else []) + ([f"{h} ours, {lbl}" for lbl, _ in sources] if both
                                                         else [f"{h} ours"])
        return out

    def ours(name: str, j: str, key: str, fmt: str, both: bool) -> list[str]:
        return [_fmt(fmt, _value(src, name, j, key)) for _, src in (sources if both else sources[:1])]

    def row(cells: list[str]) -> str:
        return "| " + " | ".join(cells) + " |"

    # a diverged run has no metrics (metrics.json: {"diverged": {...}}): marked in the tables, its reason listed
    diverged = {m: r["diverged"] for m, r in methods.items() if isinstance(r, dict) and "diverged" in r}
    main_heads = ["method", "joint", *heads()]
    lines = ["# Table 2 — performance comparison (paper vs this reproduction)", "",
             "Mean absolute values over the whole run, mode-A collisions. Ours, **plant truth**: e = q − q_d, "
             "ė = q̇ − q̇_d of the simulated plant; ours, **sensors**: what the controller measured, e from the "
             "quantised link encoder, ė from its velocity estimate x_i2. The paper's platform measured ė from "
             "its encoders, so its Table 2 compares best with the sensor columns. The plant is this project's "
             "reference plant (docs/plant.md), not the paper's: compare the relative changes, not absolute "
             "values.", "", *([note, ""] if note else []), row(main_heads), "|" + "---|" * len(main_heads)]
    for name in ("baseline", "super_twisting", "proposed"):
        if name not in methods:
            continue
        for j in joints:
            paper = PAPER_TABLE2.get(PAPER_ROW[name], {}).get(j, {})
            status = run_status(methods, checks, name, j)
            cells = [LABELS[name], j[5:]]
            for key, _, fmt, both in COLUMNS:
                cells.append(_fmt(fmt, paper.get(key)))
                cells += (_marked(methods, checks, name, j, len(sources) if both else 1, cells) if status
                          else ours(name, j, key, fmt, both))
            lines.append(row(cells))
    for ref, footnote in REFERENCES.items():
        if ref not in methods or "proposed" not in methods:
            continue
        rel_heads = ["joint", *heads()]
        lines += ["", f"## Relative change, proposed vs {VERSUS[ref]}", "", row(rel_heads),
                  "|" + "---|" * len(rel_heads)]
        for j in joints:
            bad = [n for n in ("proposed", ref) if run_status(methods, checks, n, j)]
            cells = [j[5:]]
            for key, _, _, both in COLUMNS:
                cells.append(_rel(_value(PAPER_TABLE2, "proposed", j, key), _value(PAPER_TABLE2, "baseline", j, key)))
                for _, src in (sources if both else sources[:1]):
                    if bad:
                        cells.append(f"— ({', '.join(bad)}: {run_status(methods, checks, bad[0], j)})")
                    else:
                        cells.append(_rel(_value(src, "proposed", j, key), _value(src, ref, j, key))
                                     + ("" if both else " ¹"))
            lines.append(row(cells))
        lines += ["", footnote]
    others = [m for m in methods if m not in PAPER_ROW]
    if others:
        abl_heads = ["method", "joint", *heads(paper=False), "change of mean \\|e\\| (plant truth) vs proposed"]
        lines += ["", "## Ablations of the proposed method (docs/baseline.md B2, B3)", "", row(abl_heads),
                  "|" + "---|" * len(abl_heads)]
        for m in others:
            for j in joints:
                status = run_status(methods, checks, m, j)
                n_cells = len(abl_heads) - 2
                if status:
                    cells = _marked(methods, checks, m, j, n_cells, [])
                else:
                    cells = [c for key, _, fmt, both in COLUMNS for c in ours(m, j, key, fmt, both)]
                    ok = run_status(methods, checks, "proposed", j) is None
                    cells.append(_rel(_value(methods, m, j, "mean_abs_e"), _value(methods, "proposed", j, "mean_abs_e"))
                                 if ok else "—")
                lines.append(row([m, j[5:], *cells]))
    steady_heads = ["method", "joint"]
    for q in ("e", "ė"):
        steady_heads += [f"max \\|{q}\\| [{'rad' if q == 'e' else 'rad/s'}] {lbl}" for lbl, _ in sources]
        steady_heads += [f"paper bound \\|{q}\\|"] + [f"{lbl}: pass?" for lbl, _ in sources]
    steady_heads += ["worst recovery [s]", "τ̂_F error RMS [Nm]"]
    lines += ["", "## Steady state (t ≥ 5 s, outside collision windows) vs the Section IV bounds", "",
              "Pass/fail against the paper's text bounds: proposed |e| < 2e-3 rad, |ė| < 1e-3 rad/s; existing "
              "method (B1, B4) |e| < 4e-3 rad, |ė| < 2e-3 rad/s. The ablations have no bound in the paper.", "",
              row(steady_heads), "|" + "---|" * len(steady_heads)]
    for m in methods:
        bounds = PAPER_STEADY.get(PAPER_ROW.get(m, ""), (None, None))
        for j in joints:
            status = run_status(methods, checks, m, j)
            if status:
                lines.append(row([m, j[5:], *_marked(methods, checks, m, j, len(steady_heads) - 2, [])]))
                continue
            cells = [m, j[5:]]
            for key, bound in (("steady_max_abs_e", bounds[0]), ("steady_max_abs_edot", bounds[1])):
                vals = [_value(src, m, j, key) for _, src in sources]
                cells += [_fmt("{:.3g}", v) for v in vals] + [_fmt("< {:.0e}", bound)]
                cells += [_passes(v, bound) for v in vals]
            cells += [_fmt("{:.3g}", _value(methods, m, j, "collision_recovery_s")),
                      _fmt("{:.3g}", _value(methods, m, j, "torque_estimate_rms_Nm"))]
            lines.append(row(cells))
    lines += tuning_markdown(tunings)
    lines += [sec for sec in sections if sec]
    if diverged:
        lines += ["", "## Diverged runs (no metrics)", "", "| method | t [s] | joint | reason |", "|---|---|---|---|"]
        for m, d in diverged.items():
            d = d if isinstance(d, dict) else {}
            lines.append(f"| {m} | {_fmt('{:.6g}', d.get('t_s'))} | {_fmt('{}', d.get('joint'))} | "
                         f"{d.get('reason') or '—'} |")
    return "\n".join(lines) + "\n"
