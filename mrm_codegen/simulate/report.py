"""The Table 2 comparison in Markdown: the paper's numbers beside ours, and the relative change of the
proposed method vs the baseline for both (notes §4: compare ratios, not absolute values — the plant of
notes §3 is invented)."""

from __future__ import annotations

from typing import Any

#: Table 2 of the paper (mean absolute values; units printed as "1.32e-3/rad", notes §4)
PAPER_TABLE2: dict[str, dict[str, dict[str, float]]] = {
    "baseline": {"joint1": {"mean_abs_e": 1.32e-3, "mean_abs_edot": 3.95e-4, "mean_abs_u_mNm": 95.65},
                 "joint2": {"mean_abs_e": 1.64e-3, "mean_abs_edot": 6.86e-4, "mean_abs_u_mNm": 64.72}},
    "proposed": {"joint1": {"mean_abs_e": 0.74e-3, "mean_abs_edot": 2.98e-4, "mean_abs_u_mNm": 85.27},
                 "joint2": {"mean_abs_e": 0.80e-3, "mean_abs_edot": 4.20e-4, "mean_abs_u_mNm": 57.36}},
}
#: Section IV text bounds on the steady state (rad, rad/s)
PAPER_STEADY = {"baseline": (4e-3, 2e-3), "proposed": (2e-3, 1e-3)}

COLUMNS = (("mean_abs_e", "mean \\|e\\| [rad]", "{:.3g}"), ("mean_abs_edot", "mean \\|ė\\| [rad/s]", "{:.3g}"),
           ("mean_abs_u_mNm", "mean \\|u\\| [mNm]", "{:.2f}"))
LABELS = {"baseline": "existing method (baseline B1)", "proposed": "proposed method"}


def _fmt(fmt: str, v: float | None) -> str:
    return "—" if v is None else fmt.format(v)


def _rel(new: float | None, old: float | None) -> str:
    if new is None or old in (None, 0):
        return "—"
    return f"{100.0 * (new - old) / old:+.1f} %"


def table2_markdown(methods: dict[str, dict[str, dict[str, Any]]]) -> str:
    # a diverged run has no metrics (metrics.json: {"diverged": {...}}); it is listed at the end instead
    diverged = {m: r["diverged"] for m, r in methods.items() if "diverged" in r}
    methods = {m: r for m, r in methods.items() if "diverged" not in r}
    joints = sorted({j for m in methods.values() for j in m if j.startswith("joint")}, key=lambda s: int(s[5:]))
    head = "| method | joint | " + " | ".join(f"{h} paper | {h} ours" for _, h, _ in COLUMNS) + " |"
    lines = ["# Table 2 — performance comparison (paper vs this reproduction)", "",
             "Mean absolute values over the whole run. Ours: true errors q − q_d, q̇ − q̇_d of the simulated plant "
             "(notes §3), mode-A collisions; the paper: its experiment. Absolute values are not comparable "
             "(invented plant); compare the relative changes.", "", head,
             "|" + "---|" * (2 + 2 * len(COLUMNS))]
    for name in ("baseline", "proposed"):
        if name not in methods:
            continue
        for j in joints:
            paper = PAPER_TABLE2.get(name, {}).get(j, {})
            ours = methods[name].get(j, {})
            cells = [f"{_fmt(f, paper.get(k))} | {_fmt(f, ours.get(k))}" for k, _, f in COLUMNS]
            lines.append(f"| {LABELS[name]} | {j[5:]} | " + " | ".join(cells) + " |")
    if "baseline" in methods and "proposed" in methods:
        lines += ["", "## Relative change, proposed vs baseline", "",
                  "| joint | " + " | ".join(f"{h} paper | {h} ours" for _, h, _ in COLUMNS) + " |",
                  "|" + "---|" * (1 + 2 * len(COLUMNS))]
        for j in joints:
            cells = []
            for k, _, _ in COLUMNS:
                p_new = PAPER_TABLE2["proposed"].get(j, {}).get(k)
                p_old = PAPER_TABLE2["baseline"].get(j, {}).get(k)
                cells.append(f"{_rel(p_new, p_old)} | {_rel(methods['proposed'][j][k], methods['baseline'][j][k])}")
            lines.append(f"| {j[5:]} | " + " | ".join(cells) + " |")
    others = [m for m in methods if m not in ("baseline", "proposed")]
    if others:
        lines += ["", "## Ablations of the proposed method (notes §4 B2)", "",
                  "| method | joint | " + " | ".join(h for _, h, _ in COLUMNS)
                  + " | change of mean \\|e\\| vs proposed |",
                  "|" + "---|" * (3 + len(COLUMNS))]
        for m in others:
            for j in joints:
                ours = methods[m][j]
                base = methods.get("proposed", {}).get(j, {}).get("mean_abs_e")
                lines.append(f"| {m} | {j[5:]} | " + " | ".join(_fmt(f, ours[k]) for k, _, f in COLUMNS)
                             + f" | {_rel(ours['mean_abs_e'], base)} |")
    lines += ["", "## Steady state (t ≥ 5 s, outside collision windows) vs the Section IV bounds", "",
              "| method | joint | max \\|e\\| [rad] | paper bound | max \\|ė\\| [rad/s] | paper bound | "
              "worst recovery [s] | τ̂_F error RMS [Nm] |", "|---|---|---|---|---|---|---|---|"]
    for m, res in methods.items():
        be, bed = PAPER_STEADY.get(m, (None, None))
        for j in joints:
            r = res[j]
            lines.append(f"| {m} | {j[5:]} | {_fmt('{:.3g}', r['steady_max_abs_e'])} | {_fmt('< {:.0e}', be)} | "
                         f"{_fmt('{:.3g}', r['steady_max_abs_edot'])} | {_fmt('< {:.0e}', bed)} | "
                         f"{_fmt('{:.3g}', r['collision_recovery_s'])} | "
                         f"{_fmt('{:.3g}', r['torque_estimate_rms_Nm'])} |")
    if diverged:
        lines += ["", "## Diverged runs (no metrics)", "", "| method | t [s] | joint | reason |", "|---|---|---|---|"]
        for m, d in diverged.items():
            lines.append(f"| {m} | {d['t_s']:.6g} | {_fmt('{}', d['joint'])} | {d['reason']} |")
    return "\n".join(lines) + "\n"
