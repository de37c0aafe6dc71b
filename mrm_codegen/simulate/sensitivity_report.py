"""The Markdown of the sensitivity and culprit sections of docs/simulation.md (issue 21), and the marker
replacement that writes a generated section into a document (:func:`replace_section`).

Every number comes from an :class:`~mrm_codegen.simulate.sensitivity.Outcome` (plant truth); the pass/fail
marks compare the steady maxima with the paper's Section IV bounds (``report.PAPER_STEADY``), and a run that
lost tracking or diverged says so instead of passing or failing.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from typing import Any

from mrm_codegen.simulate.report import PAPER_STEADY
from mrm_codegen.simulate.sensitivity import ELEMENT_TEXT, ELEMENTS, Elimination, Outcome, expand

OK, FAIL = "✓", "✗"


def markers(name: str, command: str) -> tuple[str, str]:
    """(start, end) comment lines of a generated section."""
    return (f"<!-- {name}: written by `{command}`; do not edit -->", f"<!-- end {name} -->")


def replace_section(text: str, start: str, end: str, section: str) -> str:
    """``text`` with everything from the line ``start`` to the line ``end`` (both kept) replaced by ``section``.
    Fails unless each marker occurs exactly once, in that order."""
    if text.count(start) != 1 or text.count(end) != 1 or text.index(start) > text.index(end):
        raise ValueError(f"expected one {start!r} followed by one {end!r}")
    pattern = re.escape(start) + r"\n.*?" + re.escape(end)
    return re.sub(pattern, lambda _: f"{start}\n{section.rstrip()}\n{end}", text, count=1, flags=re.S)


def section_of(text: str, start: str, end: str) -> str:
    """What :func:`replace_section` would replace (the body between the markers)."""
    i, j = text.index(start) + len(start) + 1, text.index(end)
    return text[i:j]


def _g(v: Any, digits: int = 2) -> str:
    return "—" if v is None else f"{v:.{digits}g}" if isinstance(v, int | float) else str(v)


def _mark(v: Any, bound: float) -> str:
    return "—" if v is None else f"{_g(v)} {OK if v < bound else FAIL}"


def _status(o: Outcome, j: int) -> str:
    s = o.status(j)
    if s == "diverged":
        d = o.diverged or {}
        where = f" (joint {d['joint']})" if d.get("joint") else ""
        return f"**diverged** at t = {d.get('t_s', float('nan')):.4g} s{where}"
    if s is not None:
        return f"**{s}** (max \\|e\\| {_g(o.checks['max_abs_e'][j])} rad)"
    return "tracks"


def sensitivity_table(outcomes: Sequence[Outcome], method: str) -> list[str]:
    """One row per variant and joint: means, steady maxima against the method's bounds, status."""
    be, bed = PAPER_STEADY[method]
    lines = [f"| variant | joint | mean \\|e\\| [rad] | mean \\|ė\\| [rad/s] | steady max \\|e\\| [rad] (< {be:g}) | "
             f"steady max \\|ė\\| [rad/s] (< {bed:g}) | status |", "|---|---|---:|---:|---:|---:|---|"]
    for o in outcomes:
        for j in range(o.n):
            m = o.joints.get(f"joint{j + 1}", {})
            bad = o.status(j) is not None
            cells = ([_g(m.get("mean_abs_e")), _g(m.get("mean_abs_edot")), "—", "—"] if bad else
                     [_g(m.get("mean_abs_e")), _g(m.get("mean_abs_edot")), _mark(m.get("steady_max_abs_e"), be),
                      _mark(m.get("steady_max_abs_edot"), bed)])
            if o.diverged is not None:
                cells = ["—"] * 4
            lines.append(f"| {o.variant.label if j == 0 else ''} | {j + 1} | " + " | ".join(cells)
                         + f" | {_status(o, j)} |")
    return lines


def bound_summary(outcomes: Sequence[Outcome], method: str) -> str:
    """Which variants meet each steady bound on every joint (tracking, not diverged)."""
    be, bed = PAPER_STEADY[method]

    def meets(o: Outcome, key: str, bound: float) -> bool:
        vals = [o.joints[j].get(key) for j in o.joints]
        return o.tracks and all(v is not None and v < bound for v in vals)

    parts = []
    for key, bound, what in (("steady_max_abs_e", be, "\\|e\\|"), ("steady_max_abs_edot", bed, "\\|ė\\|")):
        names = [o.variant.label for o in outcomes if meets(o, key, bound)]
        parts.append(f"steady {what} < {bound:g} on both joints: {', '.join(names) or '**none**'} "
                     f"({len(names)} of {len(outcomes)})")
    return "; ".join(parts) + "."


def sensitivity_section(proposed: Sequence[Outcome], baseline: Sequence[Outcome] | None,
                        settings: Mapping[str, Any]) -> str:
    lines = [f"The shipped `{settings['spec']}` with one thing changed per row, {settings['duration_s']:g} s, "
             f"collision seed {settings['seed']} ({settings['n_collisions']} mode-A pulses in the nominal run), "
             "compiled loop, plant truth (metrics as in Metrics above); pass/fail against the paper's Section IV "
             "bounds. Each row is one run of one draw (the loop is chaotic at the count level, Variation above). "
             "The two û3-off rows are the proposed method's ablation (docs/baseline.md B2), nominal and with the "
             "finer link encoder, so that the encoder's effect with and without the critic's û3 can be read "
             "side by side; B1 has no such rows.",
             "", "**Proposed method**", "", *sensitivity_table(proposed, "proposed"), "",
             "Proposed, " + bound_summary(proposed, "proposed")]
    if baseline is not None:
        k = ", ".join(f"{x:.3g}" for x in settings["baseline_k_r"])
        lines += ["", f"**Baseline B1** (k_r = {k} Nm: the nominal run's tuning, reused for every variant, not "
                  "re-tuned; docs/baseline.md)", "", *sensitivity_table(baseline, "baseline"), "",
                  "Baseline, " + bound_summary(baseline, "baseline")]
    return "\n".join(lines) + "\n"


def _pair(o: Outcome, key: str, src: str = "joints") -> str:
    if o.diverged is not None:
        return "—"
    if src == "checks":
        return " / ".join(_g(v) for v in o.checks[key])
    return " / ".join(_g(o.joints[j].get(key)) for j in sorted(o.joints))


def _verdict(o: Outcome) -> str:
    if o.diverged is not None:
        return _status(o, 0)
    lost = [j + 1 for j in range(len(o.joints)) if o.status(j)]
    if lost:
        return "**tracking lost** (joint " + ", ".join(map(str, lost)) + ")"
    near = [j + 1 for j, s in enumerate(_shares(o)) if s >= 50]
    return "tracks" if not near else ("tracks by the definition, but max \\|e\\| ≥ half the amplitude (joint "
                                      + ", ".join(map(str, near)) + ")")


def _shares(o: Outcome) -> list[float]:
    """max |e| as a share of the reference amplitude (the "tracking lost" threshold) per joint, in %."""
    return [100 * e / a for e, a in zip(o.checks["max_abs_e"], o.checks["reference_amplitude"], strict=True)]


def _share(o: Outcome) -> str:
    if o.diverged is not None:
        return "—"
    return " / ".join(f"{s:.0f} %" if s >= 10 else f"{s:.2g} %" for s in _shares(o))


def _steady_mark(o: Outcome, bound: float) -> str:
    if o.diverged is not None:
        return "—"
    return " / ".join(_mark(o.joints[j].get("steady_max_abs_e"), bound) for j in sorted(o.joints))


def culprit_table(outcomes: Sequence[Outcome], head: str) -> list[str]:
    be = PAPER_STEADY["proposed"][0]
    lines = [f"| {head} | keys | mean \\|e\\| J1 / J2 [rad] | max \\|e\\| J1 / J2 [rad] | max \\|e\\| / amplitude | "
             f"steady max \\|e\\| J1 / J2 [rad] (< {be:g}) | result |", "|---|---|---:|---:|---:|---:|---|"]
    for o in outcomes:
        name = o.variant.key.lstrip("+-")
        if name in ELEMENTS and o.variant.key.startswith("-"):
            what, keys = f"{name} fixed (as printed: {ELEMENT_TEXT[name]})", ELEMENTS[name]
        elif name in ELEMENTS:
            what, keys = f"{name}: {ELEMENT_TEXT[name]}", ELEMENTS[name]
        elif all(e in ELEMENTS for e in expand(name)):
            what, keys = f"{name} ({' + '.join(expand(name))})", tuple(k for e in expand(name) for k in ELEMENTS[e])
        else:
            what, keys = o.variant.label, ()
        lines.append(f"| {what} | {', '.join(f'`{k}`' for k in keys) or '—'} | {_pair(o, 'mean_abs_e')} | "
                     f"{_pair(o, 'max_abs_e', 'checks')} | {_share(o)} | {_steady_mark(o, be)} | {_verdict(o)} |")
    return lines


def fix_keys(fixes: Sequence[str]) -> list[str]:
    return [k for e in fixes for k in ELEMENTS[e]]


def elimination_lines(elim: Elimination, criterion: str, title: str) -> list[str]:
    """The steps of a backward elimination (:func:`~mrm_codegen.simulate.sensitivity.minimal_fixes`)."""
    be = PAPER_STEADY["proposed"][0]
    lines = [f"**{title}** (backward elimination: from the paper with every element fixed, drop one fix at a "
             f"time, least harmful printed element of the first table first; a fix stays dropped when the run "
             f"still {criterion})", "",
             "| step | fix dropped | fixes still applied | mean \\|e\\| J1 / J2 [rad] | max \\|e\\| / amplitude | "
             f"steady max \\|e\\| J1 / J2 [rad] (< {be:g}) | result | fix |", "|---|---|---|---:|---:|---:|---|---|"]
    applied = list(ELEMENTS)
    for k, (e, dropped, o) in enumerate(elim.steps):
        trial = [f for f in applied if f != e]
        lines.append(f"| {k + 1} | {e} | {', '.join(trial) or 'none'} | {_pair(o, 'mean_abs_e')} | {_share(o)} | "
                     f"{_steady_mark(o, be)} | {_verdict(o)} | {'not needed' if dropped else '**needed**'} |")
        if dropped:
            applied = trial
    return lines


def culprit_section(printed: Sequence[Outcome], fixed: Sequence[Outcome], elim: Elimination,
                    bound_elim: Elimination | None, minfix: Outcome | None, minfix_matches: bool | None,
                    settings: Mapping[str, Any]) -> str:
    be = PAPER_STEADY["proposed"][0]
    lines = [f"The proposed method, {settings['duration_s']:g} s, collision seed {settings['seed']}, compiled loop, "
             "plant truth. Every key in which `specs/paper.toml` differs from `specs/reference.toml` belongs to one "
             "printed element (docs/decisions.md); E7 and A2 are not rows: both specs keep the same value "
             "(docs/decisions.md E7, A2). \"Tracking lost\": the largest \\|e\\| of the run exceeds the "
             "reference amplitude (Metrics above).", "",
             "**The reference spec with one element as printed**", "", *culprit_table(printed, "printed element"),
             "", "**The paper as printed with one element fixed** (set to the reference's value)", "",
             *culprit_table(fixed, "fixed element"), "",
             *elimination_lines(elim, "tracks", "Which fixes the paper needs to track")]
    keys = fix_keys(elim.fixes)
    lines += ["", f"Minimal fix set: {', '.join(elim.fixes) or 'none'} (keys {', '.join(f'`{k}`' for k in keys)})."]
    for e, o in elim.necessity:
        lines.append(f"Without {e} (the other fixes of the set applied): {_verdict(o)}, max \\|e\\| "
                     f"{_pair(o, 'max_abs_e', 'checks')} rad.")
    if minfix is not None:
        m = minfix
        steady = [m.joints[j].get("steady_max_abs_e") for j in sorted(m.joints)] if m.diverged is None else []
        meets = bool(steady) and m.tracks and all(v is not None and v < be for v in steady)
        lines += ["", f"`specs/paper_minfix.toml` ({'equals' if minfix_matches else '**differs from**'} the paper "
                  f"with this set fixed): {_verdict(m)}; mean \\|e\\| {_pair(m, 'mean_abs_e')} rad, mean \\|ė\\| "
                  f"{_pair(m, 'mean_abs_edot')} rad/s, steady max \\|e\\| {_pair(m, 'steady_max_abs_e')} rad "
                  f"({'within' if meets else '**not** within'} the paper's {be:g} rad), steady max \\|ė\\| "
                  f"{_pair(m, 'steady_max_abs_edot')} rad/s."]
    if bound_elim is not None:
        lines += ["", *elimination_lines(bound_elim, f"tracks with steady max \\|e\\| < {be:g} rad on both joints",
                                         "Which fixes the paper needs to meet the steady \\|e\\| bound"), "",
                  f"Fixes needed for the steady bound: {', '.join(bound_elim.fixes) or 'none'}."]
        for e, o in bound_elim.necessity:
            lines.append(f"Without {e} (the other fixes of that set applied): {_verdict(o)}, steady max \\|e\\| "
                         f"{_steady_mark(o, be)} rad.")
    return "\n".join(lines) + "\n"
