"""The outputs of ``tune``: the candidates read back from the study, the Pareto front of certified margin vs
performance, the binding condition of the uncertified ones, the best certified gain set as a spec
(``best.toml``, confirmed once more at verify's own tolerance) and report.md / report.json / pareto.png."""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mrm_codegen import __version__, output
from mrm_codegen.spec.dump import dump_spec
from mrm_codegen.spec.schema import Spec
from mrm_codegen.tune import space, task
from mrm_codegen.tune.report import _pyplot, fmt, md
from mrm_codegen.verify import dependence

#: the record of a tune folder: report.json ``files``, the study its working file (mrm_codegen/output.py)
RECORD = output.RECORDS["tune"]

#: what the T1 closed forms prove (verify's statement of Theorem 1, docs/conditions.md §1): S' depends on the
#: identifier basis and the reference only, so over the searched gains T1a/T1b hold exactly when these do
CLOSED_FORM = ("T1a: alpha_iv > 2 W_bar S' and T1b: gamma_iv > beta_iv 2 W_bar S', S' = sup ||d sigma_iv / d xhat_iv|| "
               "fixed by the identifier basis and the reference (not by the searched gains): both hold for any "
               "alpha_iv, beta_iv, gamma_iv once W_bar < min(alpha_iv, gamma_iv / beta_iv) / (2 S'), so Theorem 1 "
               "alone never makes the search infeasible; verify's remedy of each failing condition gives its bound")


def candidates(study: Any, searched: frozenset[str]) -> list[dict[str, Any]]:
    """The evaluated candidates; a certified one's margin and binding condition are those of the conditions
    the searched gains act on (:func:`~mrm_codegen.tune.task.search_margin`), an uncertified one's are verify's
    (the condition that fails)."""
    import optuna

    out = []
    for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,)):
        r = t.user_attrs.get("result") or {}
        v = r.get("verdicts") or {}
        m = r.get("metrics") or {}
        margin, binding = v.get("margin"), v.get("binding")
        if v.get("certified"):
            margin, binding = task.search_margin(r.get("conditions", []), searched)
        out.append({"number": t.number, "gains": dict(t.params), "certified": bool(v.get("certified")),
                    "margin": margin, "binding": binding, "binding_remedy": v.get("binding_remedy"),
                    "not_proved": v.get("not_proved", []), "error": r.get("error"),
                    **{k: m.get(k) for k in task.METRICS}, "conditions": r.get("conditions", [])})
    return out


def _dominates(a: dict[str, Any], b: dict[str, Any]) -> bool:
    ka = (a["steady_max_abs_e"], a["mean_abs_u_mNm"], -a["margin"])
    kb = (b["steady_max_abs_e"], b["mean_abs_u_mNm"], -b["margin"])
    return all(x <= y for x, y in zip(ka, kb, strict=True)) and ka != kb


def pareto(cands: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The certified candidates no other certified one beats in steady max |e|, mean |u| and margin."""
    ok = [c for c in cands if c["certified"] and c["steady_max_abs_e"] is not None and c["margin"] is not None
          and c["mean_abs_u_mNm"] is not None]
    front = [c for c in ok if not any(_dominates(o, c) for o in ok)]
    return sorted(front, key=lambda c: c["steady_max_abs_e"])


#: how the best certified candidate was chosen (report.json's ``best.ranked_by``)
BY_STEADY_E = "lowest steady max |e| on the Pareto front"
BY_MARGIN = ("largest certified margin (fallback: no certified candidate has a steady max |e| and a mean |u| "
             "— a run diverged or its steady window was empty — so the Pareto front is empty)")


def choose_best(cands: list[dict[str, Any]], front: list[dict[str, Any]]) -> tuple[dict[str, Any] | None, str]:
    """The best certified candidate and how it was chosen: the Pareto front's lowest steady max |e|; when the
    front is empty but certified candidates exist, the one with the largest certified margin (a candidate
    without one last; ties: the earlier candidate) — a certified gain set is never discarded for want of a
    ranking metric."""
    if front:
        return front[0], BY_STEADY_E
    certified = [c for c in cands if c["certified"]]
    if not certified:
        return None, ""
    best = max(certified, key=lambda c: (c["margin"] is not None, c["margin"] or 0.0, -c["number"]))
    return best, BY_MARGIN


def _brief(c: dict[str, Any] | None) -> dict[str, Any] | None:
    return None if c is None else {k: v for k, v in c.items() if k != "conditions"}


@dataclass(frozen=True)
class TuneOutcome:
    """What the study found: report.json's document (without its file record), and the candidates, the
    Pareto front and the shipped gains' candidate the figure draws."""

    result: dict[str, Any]
    cands: list[dict[str, Any]]
    front: list[dict[str, Any]]
    shipped: dict[str, Any] | None
    best_gains: dict[str, float] | None  #: the best certified candidate's gains when best.toml is written


def tune_outcome(study: Any, spec: Spec, doc: dict[str, Any], params: list[space.Param], settings: dict[str, Any],
                 spec_shown: str, client: Any, kw: dict[str, Any]) -> TuneOutcome:
    """The candidates read back from the study, the Pareto front, the best certified candidate confirmed once
    more at verify's own tolerance on the cluster (best.toml must pass verify), the closest uncertified one."""
    cands = candidates(study, frozenset(p.name for p in params))
    front = pareto(cands)
    shipped = next((c for c in cands if c["number"] == 0), None)
    best, ranked_by = choose_best(cands, front)
    confirmed = None
    if best is not None:
        res = client.submit(task.evaluate, doc, best["gains"], (), duration=kw["duration"], pure=False).result()
        confirmed = res["verdicts"]
    uncertified = [c for c in cands if not c["certified"]]
    closest = max(uncertified, key=lambda c: -1e300 if c["margin"] is None else c["margin"], default=None)
    result = {
        "tool": {"name": RECORD.name, "version": __version__},
        "spec": {"name": spec.meta.name, "file": spec_shown},
        "settings": settings,
        "candidates_evaluated": len(cands),
        "certified": sum(c["certified"] for c in cands),
        "shipped": _brief(shipped),
        "shipped_clipped": shipped is not None and any(
            shipped["gains"][p.key] != doc["gains"][p.name][p.joint - 1] for p in params),
        "best": None if best is None else {**_brief(best), "ranked_by": ranked_by,
                                           "confirmed_at_verify_tolerance": confirmed,
                                           "spec": "best.toml" if confirmed and confirmed["certified"] else None},
        "pareto_front": [_brief(c) for c in front],
        "uncertified_binding": dict(Counter(c["binding"] for c in uncertified).most_common()),
        "closest_uncertified": closest,
        "closed_form": CLOSED_FORM,
        "candidates": [_brief(c) for c in cands],
    }
    written = best["gains"] if result["best"] and result["best"]["spec"] else None
    return TuneOutcome(result, cands, front, shipped, written)


def write_outputs(out: Path, shown: str, study: Any, spec: Spec, doc: dict[str, Any], params: list[space.Param],
                  settings: dict[str, Any], spec_shown: str, client: Any, kw: dict[str, Any]) -> dict[str, Any]:
    """Write the tune folder through :func:`mrm_codegen.output.replace_folder`: ``best.toml`` (when the best
    candidate is confirmed), report.md, pareto.png, then report.json with the record of the others; the
    study (the record's working file) is carried over into the new folder. Returns report.json's document."""
    got = tune_outcome(study, spec, doc, params, settings, spec_shown, client, kw)

    def fill(stage: Path) -> None:
        if got.best_gains is not None:  # relative paths in it are written for its final folder, out
            best = dump_spec(space.build(space.with_gains(doc, got.best_gains), "best candidate"), folder=out)
            (stage / "best.toml").write_text(best, encoding="utf-8")
        (stage / "report.md").write_text(markdown(got.result, shown), encoding="utf-8")
        _figure(got.cands, got.front, got.shipped, stage / "pareto.png")
        record = {**got.result, "files": output.file_record(stage, RECORD)}  # written last: it lists the others
        (stage / "report.json").write_text(json.dumps(record, indent=1) + "\n", encoding="utf-8")

    output.replace_folder(out, shown, RECORD, fill)
    return got.result


def summary_line(name: str, result: dict[str, Any], out: Path) -> str:
    b = result["best"]
    if b and b["spec"]:
        by = "" if b["ranked_by"] == BY_STEADY_E else " (by certified margin: no certified candidate has a steady " \
                                                       "max |e|)"
        what = (f"best certified{by}: steady max |e| {fmt(b['steady_max_abs_e'])} rad, mean |u| "
                f"{fmt(b['mean_abs_u_mNm'])} mNm, margin {fmt(b['margin'])} -> {out}/best.toml")
    elif b:  # certified in the search, not when evaluated once more: say so, not "none found"
        what = (f"the best certified candidate #{b['number']} is not certified when evaluated again "
                f"(binding {(b['confirmed_at_verify_tolerance'] or {}).get('binding')}); no best.toml")
    else:
        c = result["closest_uncertified"] or {}
        what = f"no certified gain set found; closest binds on {c.get('binding')}"
    return (f"tune {name}: {result['candidates_evaluated']} candidates, {result['certified']} certified; {what}; "
            f"{out}/report.md")


def _metrics_row(label: str, c: dict[str, Any] | None) -> str:
    if c is None:
        return f"| {label} | n/a | n/a | n/a | n/a | n/a |"
    return (f"| {label} | {'yes' if c['certified'] else 'no'} | {fmt(c['margin'])} | `{c['binding']}` | "
            f"{fmt(c['steady_max_abs_e'])} | {fmt(c['mean_abs_e'])} | {fmt(c['mean_abs_u_mNm'])} |")


def _shipped_label(r: dict[str, Any]) -> str:
    return "shipped gains (clipped into the box)" if r["shipped_clipped"] else "shipped gains"


def _acted_on(space_rows: list[Any]) -> str:
    """The families of required conditions the searched gains (keys ``name[jK]``) act on, as verify declares."""
    searched = {key.partition("[")[0] for key, _, _ in space_rows}
    fams = [fam for fam, names in dependence.reads().items() if names & searched]
    return ", ".join(fams) if fams else "none"


def markdown(r: dict[str, Any], shown: str) -> str:
    st = r["settings"]
    head = ("| candidate | certified | margin | binding | steady max \\|e\\| [rad] | mean \\|e\\| [rad] | "
            "mean \\|u\\| [mNm] |\n|---|---|---|---|---|---|---|")
    lines = [f"# Tune: spec `{r['spec']['name']}`", "",
             f"- spec file `{r['spec']['file']}`; {r['candidates_evaluated']} candidates, {r['certified']} certified "
             f"(every required condition PROVED); each over {st['seeds']} runs of {st['duration_s']:g} s (seed k, "
             "plant draw k-1: draw 0 the spec's plant, others true friction within Table 1's rho)",
             "- searched: " + ", ".join(f"`{k}` in [{lo:g}, {hi:g}]" for k, lo, hi in st["space"]),
             "- margin: for a certified candidate the smallest margin of the required conditions the searched "
             f"gains act on (here {_acted_on(st['space'])}: the conditions verify declares they read, "
             "docs/tuning.md), and binding the condition that has it; for an uncertified one verify's failing "
             "condition", ""]
    b = r["best"]
    if b and b["spec"]:
        lines += ["## Best certified gain set (`best.toml`, passes `mrm-codegen verify`)", "",
                  f"Chosen by {md(b['ranked_by'])}.", "", head,
                  _metrics_row("best certified", b), _metrics_row(_shipped_label(r), r["shipped"]), "",
                  "| gain | best | shipped |", "|---|---|---|"]
        for k, v in b["gains"].items():
            sv = (r["shipped"] or {}).get("gains", {}).get(k)
            lines.append(f"| `{k}` | {fmt(v)} | {fmt(sv)} |")
    else:
        c = r["closest_uncertified"]
        if b:  # certified in the search, not when evaluated once more (the summary line says the same)
            lines += ["## The best certified candidate is not confirmed", "",
                      f"Candidate #{b['number']} was certified in the search but not when evaluated again; no "
                      "`best.toml` is written.", ""]
        lines += ["## No certified gain set found within the budget", "",
                  "This is not a proof that none exists in the searched space.", ""] if not b else []
        if c:
            lines += [head, _metrics_row("closest", c), _metrics_row(_shipped_label(r), r["shipped"]), "",
                      f"Closest candidate binds on `{c['binding']}`: {c.get('binding_remedy') or 'no remedy stated'}."]
            for row in c["conditions"]:
                if row["verdict"] != "PROVED":
                    lines.append(f"- `{row['id']}` {row['verdict']} margin {fmt(row['margin'])}: "
                                 f"{md(row['remedy'] or '')}")
    lines += ["", f"Closed form: {r['closed_form']}.", "", "## Pareto front of the certified candidates", "", head]
    lines += [_metrics_row(f"#{c['number']}", c) for c in r["pareto_front"]] or ["| none | | | | | | |"]
    lines += ["", "## Uncertified candidates by binding condition", "", "| binding | candidates |", "|---|---|"]
    lines += [f"| `{k}` | {n} |" for k, n in r["uncertified_binding"].items()] or ["| none | 0 |"]
    lines += ["", "![Pareto](pareto.png)", ""]
    return "\n".join(lines)


def _figure(cands: list[dict[str, Any]], front: list[dict[str, Any]], shipped: dict[str, Any] | None,
            path: Path) -> None:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for cert, colour, label in ((True, "tab:green", "certified"), (False, "tab:grey", "not certified")):
        pts = [(c["steady_max_abs_e"], c["margin"]) for c in cands if c["certified"] is cert
               and c["steady_max_abs_e"] is not None and c["margin"] is not None]
        if pts:
            ax.scatter(*zip(*pts, strict=True), s=14, c=colour, label=label, alpha=0.8)
    if front:
        ax.plot([c["steady_max_abs_e"] for c in front], [c["margin"] for c in front], "-", c="tab:green", lw=1)
    if shipped and shipped["steady_max_abs_e"] is not None and shipped["margin"] is not None:
        ax.scatter([shipped["steady_max_abs_e"]], [shipped["margin"]], marker="*", s=120, c="tab:red",
                   label="shipped gains")
    ax.set_xscale("log")
    ax.set_yscale("symlog", linthresh=1e-3)
    ax.axhline(0.0, c="k", lw=0.5)
    ax.set_xlabel("steady max |e| [rad] (mean over runs)")
    ax.set_ylabel("certified margin (>= 0 with all PROVED)")
    if ax.get_legend_handles_labels()[0]:  # no point has both numbers (e.g. every run diverged): no legend
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, "no candidate has a steady max |e| and a margin", ha="center", va="center",
                transform=ax.transAxes)
    fig.tight_layout()
    fig.savefig(path, dpi=110, metadata={"Software": None})
    plt.close(fig)
