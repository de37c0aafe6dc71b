"""Sections of table2.md for the decomposition metrics (:mod:`.decompose`) and the statistics over seeds
(:mod:`.seeds`, :mod:`.statistics`). Each function returns one Markdown section (or ""), passed to
:func:`.report.table2_markdown` in ``sections``."""

from __future__ import annotations

from typing import Any

from mrm_codegen.simulate import statistics as st
from mrm_codegen.simulate.decompose import PERCENTILE, REVERSAL_WINDOW_S
from mrm_codegen.simulate.report import LOST, PAPER_TABLE2, _fmt, _marked, _rel, run_status
from mrm_codegen.simulate.seeds import EXISTING


def _row(cells: list[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def _head(cells: list[str]) -> list[str]:
    return [_row(cells), "|" + "---|" * len(cells)]


def _pair(a: Any, b: Any, fmt: str = "{:.3g}") -> str:
    return f"{_fmt(fmt, a)} / {_fmt(fmt, b)}"


def paper_ratio(name: str, joint: str) -> float | None:
    """The paper's Table 2 mean |ė| / mean |e| [1/s] of a method it reports (None otherwise)."""
    p = PAPER_TABLE2.get(name, {}).get(joint)
    return None if p is None else p["mean_abs_edot"] / p["mean_abs_e"]


def decomposition_markdown(decomp: dict[str, Any], methods: dict[str, Any], checks: dict[str, Any]) -> str:
    """The compact "what the disagreements are made of" section (docs/simulation.md, Metrics)."""
    rows = [(m, j) for m, d in decomp.items() if d for j in sorted((k for k in d if k.startswith("joint")),
                                                                     key=lambda s: int(s[5:]))]
    if not rows:
        return ""
    heads = ["method", "joint", f"steady p{PERCENTILE:.0f} \\|ė\\| [rad/s] truth / sensors",
             f"steady max \\|ė\\| outside ±{REVERSAL_WINDOW_S:g} s of reversals, truth / sensors",
             "mean \\|ė\\| / mean \\|e\\| [1/s] truth / sensors / paper", "α_e [1/s]", "paper bound \\|e\\|, \\|ė\\|",
             "worst recovery into the paper bound [s]: \\|e\\| and \\|ė\\| / \\|e\\| / \\|ė\\|",
             f"pulses not recovered into it (of {max((c or {}).get('n_collisions', 0) for c in checks.values())}): "
             "same three", "τ̂_F − τ_J bias / spread [Nm]"]
    lines = ["", "## What the disagreements are made of (docs/simulation.md, Metrics)", "",
             f"Plant truth unless said. Steady: t ≥ 5 s outside collision windows. Reversals: the sign changes of "
             f"q̇_d (±{REVERSAL_WINDOW_S:g} s excluded). The paper's mean \\|ė\\| / mean \\|e\\| is its Table 2 "
             "ratio. Recovery: settling into the paper's fixed Section IV bound of the method's kind (proposed "
             "and its variants: 2e-3 rad, 1e-3 rad/s; other methods: 4e-3 rad, 2e-3 rad/s) for 0.1 s within "
             "1 s of the pulse's end; 1 s when it does not. The τ̂_F error splits its RMS: bias² + spread² = "
             "RMS².", "", *_head(heads)]
    for m, j in rows:
        if run_status(methods, checks, m, j):
            lines.append(_row([m, j[5:], *_marked(methods, checks, m, j, len(heads) - 2, [])]))
            continue
        d = decomp[m][j]
        sen = d.get("sensors") or {}
        rec, miss = d.get("recovery_into_paper_bound_s") or {}, d.get("not_recovered_into_paper_bound") or {}
        b = d["paper_bound"]
        lines.append(_row([
            m, j[5:], _pair(d["steady_p99_abs_edot"], sen.get("steady_p99_abs_edot")),
            _pair(d["steady_max_abs_edot_outside_reversals"], sen.get("steady_max_abs_edot_outside_reversals")),
            f"{_pair(d['mean_abs_edot_over_mean_abs_e_per_s'], sen.get('mean_abs_edot_over_mean_abs_e_per_s'))} / "
            f"{_fmt('{:.2f}', paper_ratio(m, j))}", _fmt("{:g}", d["alpha_e_per_s"]),
            f"{b['abs_e_rad']:.0e}, {b['abs_edot_rad_s']:.0e} ({b['of']})",
            " / ".join(_fmt("{:.3g}", rec.get(k)) for k in ("e_and_edot", "e", "edot")),
            " / ".join(_fmt("{}", miss.get(k)) for k in ("e_and_edot", "e", "edot")),
            _pair(d["tau_F_error_bias_Nm"], d["tau_F_error_spread_Nm"])]))
    return "\n".join(lines)


def _pm(s: dict[str, Any], fmt: str = "{:.3g}") -> str:
    if s.get("mean") is None:
        return "—"
    if s.get("half_width") is None:
        return f"{fmt.format(s['mean'])} (n = 1)"
    return f"{fmt.format(s['mean'])} ± {s['half_width']:.2g}"


def _num(v: float, sign: str = "") -> str:
    """A percentage: one decimal from 1 % up, two significant digits below (a 0.03 % change is not "0.0")."""
    return f"{v:{sign}.1f}" if abs(v) >= 1 else f"{v:{sign}.2g}"


def _pct(s: dict[str, Any]) -> str:
    if s.get("mean") is None:
        return "—"
    if s.get("half_width") is None:
        return f"{_num(100 * s['mean'], '+')} % (n = 1)"
    return f"{_num(100 * s['mean'], '+')} ± {_num(100 * s['half_width'])} %"


#: (source, key, header) of the table over seeds
SUMMARY = (("truth", "mean_abs_e", "mean \\|e\\| [rad] truth"), ("sensors", "mean_abs_e", "mean \\|e\\| sensors"),
           ("truth", "mean_abs_edot", "mean \\|ė\\| [rad/s] truth"),
           ("sensors", "mean_abs_edot", "mean \\|ė\\| sensors"), ("truth", "mean_abs_u_mNm", "mean \\|u\\| [mNm]"),
           ("truth", "steady_max_abs_e", "steady max \\|e\\| truth"),
           ("truth", "steady_max_abs_edot", "steady max \\|ė\\| truth"))
QUANTITY = {"mean_abs_e": "mean \\|e\\|", "mean_abs_edot": "mean \\|ė\\|", "mean_abs_u_mNm": "mean \\|u\\|"}


def _verdict(c: dict[str, Any]) -> str:
    if c.get("holm_p") is None:
        return "—"
    if c["significant"]:
        return ("lower" if (c.get("mean") or 0) < 0 else "higher") + f" (significant, p = {c['holm_p']:.2g})"
    return f"no significant difference (p = {c['holm_p']:.2g})"


def statistics_markdown(stats: dict[str, Any]) -> str:
    """The Table 2 over seeds with intervals, the paired relative changes with their tests, and the runs
    that were not averaged (lost tracking or diverged on a seed)."""
    seeds = stats["seeds"]
    n_seeds = len(seeds)
    summ = stats["summary"]
    comps = stats["comparisons"]
    n_tests = sum(c["wilcoxon_p"] is not None for c in comps)
    seed_text = f"{seeds[0]}–{seeds[-1]}" if seeds == list(range(seeds[0], seeds[0] + n_seeds)) else (
        ", ".join(map(str, seeds)))
    lines = ["", f"## Over {n_seeds} collision seeds: mean ± {st.CONFIDENCE:.0%} interval", "",
             f"Seeds {seed_text} (the spec's collision seed and the next {n_seeds - 1}); the figures and the "
             f"tables above are of seed {stats['figures_seed']}. The baselines' gains (B1's k_r, B4's k1, k2) are "
             f"tuned once, on seed {stats['tuning_seed']} (the tuning seed), and used on every seed, so the other "
             "seeds are held out. "
             f"Each entry: the mean over the seeds on which the run is valid ± the half width of the two-sided "
             f"{st.CONFIDENCE:.0%} Student t interval of the mean; runs that lost tracking or diverged on a joint "
             "are counted in the third column, not averaged.", "",
             *_head(["method", "joint", f"valid / lost / diverged of {n_seeds}", *(h for _, _, h in SUMMARY)])]
    for m, per in summ.items():
        for j, s in per.items():
            count = f"{s['n_valid']} / {s['n_tracking_lost']} / {s['n_diverged']}" + (
                f" ({s['n_not_run']} not run)" if s["n_not_run"] else "")
            lines.append(_row([m, j[5:], count, *(_pm(s[src][key]) for src, key, _ in SUMMARY)]))
    if comps:
        lines += ["", "## Relative changes over the seeds (paired by seed) and their tests", "",
                  f"Per seed (method − versus) / versus on the seeds where both runs are valid; the mean ± the "
                  f"half width of its {st.CONFIDENCE:.0%} Student t interval. Test: Wilcoxon signed-rank, "
                  "two-sided, of the per-seed differences (exact null distribution for n ≤ 50 without zero or tied "
                  f"differences). α = {st.ALPHA} family-wise: the p-values of the {n_tests} tests of this table are "
                  "Holm-adjusted, and the verdict uses the adjusted p (the raw p beside it).", "",
                  *_head(["method", "versus", "joint", "quantity", "paper", "mean change ± 95 %", "Wilcoxon p",
                          "Holm p", "verdict", "pairs"])]
        empty = set()
        for c in comps:
            group = (c["method"], c["versus"], c["joint"])
            if not any(x["n"] for x in comps if (x["method"], x["versus"], x["joint"]) == group):
                if group not in empty:  # one row, not one per quantity: "Runs not averaged" says why
                    empty.add(group)
                    lines.append(_row([*group[:2], group[2][5:], "all", "—", "— (no seed on which both runs are "
                                       "valid)", "—", "—", "—", "0"]))
                continue
            paper = "—"
            if c["method"] == "proposed" and c["versus"] in EXISTING and c["source"] == "truth":
                pp, pb = (PAPER_TABLE2[k].get(c["joint"], {}).get(c["key"]) for k in ("proposed", "baseline"))
                paper = _rel(pp, pb)
            by_construction = c["key"] == "mean_abs_u_mNm" and {c["method"], c["versus"]} == {"proposed", "baseline"}
            lines.append(_row([c["method"], c["versus"], c["joint"][5:], f"{QUANTITY[c['key']]} ({c['source']})",
                               paper, _pct(c) + (" ²" if by_construction else ""),
                               _fmt("{:.2g}", c["wilcoxon_p"]), _fmt("{:.2g}", c["holm_p"]), _verdict(c),
                               str(c["n"])]))
        if any(c["key"] == "mean_abs_u_mNm" for c in comps if {c["method"], c["versus"]} == {"proposed", "baseline"}):
            lines += ["", f"² By construction on the tuning seed {stats['tuning_seed']} (k_r matches the Table 2 "
                      "ratio of mean |u| there, docs/baseline.md); held out on the other seeds."]
    lines += _not_averaged(stats)
    return "\n".join(lines)


def _not_averaged(stats: dict[str, Any]) -> list[str]:
    seeds = stats["seeds"]
    rows = []
    for m, per in stats["per_seed"].items():
        for j, status in per["status"].items():
            lost = [str(s) for s, x in zip(seeds, status, strict=True) if x == LOST]
            bad = [str(s) for s, x in zip(seeds, status, strict=True) if x not in (None, LOST)]
            if lost or bad:
                worst = max((v for v, x in zip(per["max_abs_e"][j], status, strict=True) if x == LOST and v),
                            default=None)
                every = f"all {len(seeds)}"
                rows.append(_row([m, j[5:], (every if len(lost) == len(seeds) else ", ".join(lost)) or "—",
                                  _fmt("{:.3g}", worst), (every if len(bad) == len(seeds) else ", ".join(bad)) or "—"]))
    if not rows:
        return []
    return ["", "## Runs not averaged (lost tracking or diverged on a seed)", "",
            *_head(["method", "joint", "seeds: tracking lost", "largest max \\|e\\| of those [rad]",
                    "seeds: diverged or not run"]), *rows]
