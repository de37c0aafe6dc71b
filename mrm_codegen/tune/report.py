"""The outputs of ``sweep`` and ``tune``: report.json (everything), report.md (what a reader needs), figures."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from mrm_codegen import __version__
from mrm_codegen.tune import task

METRIC_LABELS = {"mean_abs_e": "mean |e| [rad]", "steady_max_abs_e": "steady max |e| [rad]",
                 "mean_abs_u_mNm": "mean |u| [mNm]"}


def fmt(x: float | None) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.4g}"


def md(text: str) -> str:
    """Text for a Markdown table cell (a bare | would end the cell)."""
    return text.replace("|", "\\|")


def distribution(values: list[float | None]) -> dict[str, Any]:
    v = np.array([x for x in values if x is not None], dtype=float)
    if v.size == 0:
        return {"n": 0, "min": None, "median": None, "p95": None, "max": None, "mean": None}
    return {"n": int(v.size), "min": float(v.min()), "median": float(np.median(v)),
            "p95": float(np.percentile(v, 95)), "max": float(v.max()), "mean": float(v.mean())}


def sweep_json(shown: str, name: str, duration: float, seeds: int, draws: int, vary: tuple, nominal: dict,
               rows: list[dict[str, Any]]) -> dict[str, Any]:
    return {
        "tool": {"name": "mrm-codegen sweep", "version": __version__},
        "spec": {"name": name, "file": shown},
        "settings": {"duration_s": duration, "seeds": seeds, "draws": draws,
                     "vary": [{"path": v.path, "low": v.low, "high": v.high, "log": v.log} for v in vary],
                     "draws_mean": "draw 0: the spec's plant; draw k > 0: true friction uniform in model ± rho "
                                   "(Table 1, Property 1) and every --vary field uniform (log-uniform with :log) in "
                                   "its range"},
        "nominal": {**nominal.get("verdicts", {}), "conditions": nominal.get("conditions", [])},
        "summary": {k: distribution([r[k] for r in rows]) for k in task.METRICS}
        | {"runs": len(rows), "diverged": sum(r["diverged"] is not None for r in rows),
           "plant_conditions_not_proved": sum(not r["plant_conditions_proved"] for r in rows)},
        "runs": sorted(rows, key=lambda r: (r["seed"], r["draw"])),
    }


def worst_cases(rows: list[dict[str, Any]], n: int) -> list[dict[str, Any]]:
    """The n worst runs by steady max |e| (diverged first), each with the spec file that re-runs it."""
    def key(r: dict[str, Any]) -> float:
        return math.inf if r["diverged"] else (r["steady_max_abs_e"] or r["mean_abs_e"] or 0.0)
    out = []
    for r in sorted(rows, key=key, reverse=True)[:n]:
        out.append({"seed": r["seed"], "draw": r["draw"], "steady_max_abs_e": r["steady_max_abs_e"],
                    "mean_abs_e": r["mean_abs_e"], "mean_abs_u_mNm": r["mean_abs_u_mNm"],
                    "diverged": r["diverged"], "spec": f"worst/seed{r['seed']}-draw{r['draw']}.toml"})
    return out


def sweep_markdown(doc: dict[str, Any], out_shown: str) -> str:
    s, st, nom = doc["summary"], doc["settings"], doc["nominal"]
    lines = [f"# Sweep: spec `{doc['spec']['name']}`", "",
             f"- spec file `{doc['spec']['file']}`; {s['runs']} runs of {st['duration_s']:g} s: collision seeds "
             f"1..{st['seeds']} × plant draws 0..{st['draws'] - 1} ({st['draws_mean']})",
             f"- varied: {_varied(st['vary'])}",
             "- required conditions of the spec's gains: "
             + ("**all PROVED**" if nom.get("certified") else
                f"**not all PROVED** (not proved: {', '.join(nom.get('not_proved', [])) or 'n/a'}; binding "
                f"`{nom.get('binding')}`)"),
             f"- diverged runs: {s['diverged']}; runs whose plant breaks Property 1/3 (a --vary beyond rho): "
             f"{s['plant_conditions_not_proved']}", "",
             "| metric | min | median | p95 | max |", "|---|---|---|---|---|"]
    for k, label in METRIC_LABELS.items():
        d = s[k]
        lines.append(f"| {md(label)} | {fmt(d['min'])} | {fmt(d['median'])} | {fmt(d['p95'])} | {fmt(d['max'])} |")
    lines += ["", "Worst cases (re-run one with `mrm-codegen simulate --spec <spec> --method proposed "
              f"--duration {st['duration_s']:g}`; the spec carries the seed and the drawn plant):", "",
              "| seed | draw | steady max \\|e\\| [rad] | mean \\|e\\| [rad] | mean \\|u\\| [mNm] | spec |",
              "|---|---|---|---|---|---|"]
    for w in doc.get("worst", []):
        e = "diverged" if w["diverged"] else fmt(w["steady_max_abs_e"])
        lines.append(f"| {w['seed']} | {w['draw']} | {e} | {fmt(w['mean_abs_e'])} | {fmt(w['mean_abs_u_mNm'])} | "
                     f"`{out_shown}/{w['spec']}` |")
    lines += _by_vary(doc)
    lines += ["", "![distributions](sweep.png)", ""]
    return "\n".join(lines)


#: runs listed one by one under "By --vary value" (a larger sweep: report.json's runs)
MAX_LISTED = 100


def _by_vary(doc: dict[str, Any]) -> list[str]:
    """The runs sorted by their first --vary field, with its drawn values and the p-player's relative change of
    the game value at them (docs/conditions.md §4): whether tracking follows the varied field (e.g. cost.R)."""
    vary = doc["settings"]["vary"]
    runs = [r for r in doc["runs"] if r.get("vary")]
    if not vary or not runs:
        return []
    first = vary[0]["path"]

    def key(r: dict[str, Any]) -> float:
        v = r["vary"].get(first)
        v = max(v) if isinstance(v, list) else v
        return math.inf if v is None else float(v)

    heads = ["seed", "draw", *(f"`{v['path']}`" for v in vary), "p-player P/P₀ − 1", "mean \\|e\\| [rad]",
             "steady max \\|e\\| [rad]"]
    lines = ["", f"By --vary value (sorted by `{first}`; draw 0 is the spec's own, unvaried; P/P₀ − 1 is how much "
             "the p-player changes the scalar game's value, docs/conditions.md §4):", "",
             "| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]

    def cell(v: Any) -> str:
        return " / ".join(fmt(x) for x in v) if isinstance(v, list) else fmt(v)

    for r in sorted(runs, key=key)[:MAX_LISTED]:
        e = "diverged" if r.get("diverged") else fmt(r.get("mean_abs_e"))
        lines.append("| " + " | ".join([str(r["seed"]), str(r["draw"]), *(cell(r["vary"].get(v["path"]))
                                                                        for v in vary),
                                        cell(r.get("p_player_relative_change")), e,
                                        fmt(r.get("steady_max_abs_e"))]) + " |")
    if len(runs) > MAX_LISTED:
        lines.append(f"| … {len(runs) - MAX_LISTED} more in report.json |" + " |" * (len(heads) - 1))
    return lines


def _varied(vary: list[dict[str, Any]]) -> str:
    return ", ".join("`{path}` in [{low:g}, {high:g}]".format(**v) + (" (log-uniform)" if v.get("log") else "")
                     for v in vary) or "none"


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def sweep_figure(rows: list[dict[str, Any]], path: Path) -> None:
    plt = _pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.2))
    for ax, (k, label) in zip(axes, METRIC_LABELS.items(), strict=True):
        v = [r[k] for r in rows if r[k] is not None]
        if v:
            ax.hist(v, bins=max(5, min(30, len(v) // 2)), color="tab:blue", alpha=0.8)
        else:  # e.g. steady max |e| of runs shorter than the steady window (simulate/metrics.py)
            ax.text(0.5, 0.5, "n/a in every run", ha="center", va="center", transform=ax.transAxes)
            ax.set_yticks([])
        ax.set_xlabel(label)
    axes[0].set_ylabel("runs")
    fig.tight_layout()
    fig.savefig(path, dpi=110, metadata={"Software": None})
    plt.close(fig)
