"""The "Tuning of the baselines" section of ``table2.md``: what each baseline's tuning procedure (docs/baseline.md
B1, B4) chose and what it achieved, from the ``settings`` blocks of metrics.json it wrote."""

from __future__ import annotations

from typing import Any


def _g(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, int | float) else "—"


def _joints(vals: Any) -> str:
    return " / ".join(_g(v) for v in vals) if isinstance(vals, list) else "—"


def tuning_markdown(tunings: dict[str, Any] | None) -> list[str]:
    """Lines of the section (none without a tuning); ``tunings`` maps "baseline" and "super_twisting" to their
    ``settings`` blocks (or None)."""
    b1, b4 = (tunings or {}).get("baseline"), (tunings or {}).get("super_twisting")
    if not (b1 or b4):
        return []
    out = ["", "## Tuning of the baselines (docs/baseline.md)", "", "Values per joint (joint 1 / joint 2)."]
    if b1:
        out += ["", f"- **B1**: k_r = {_joints(b1.get('k_r_Nm'))} Nm (φ_b = {_g(b1.get('phi_b_rad_s'))} rad/s), "
                f"tuned so that mean \\|u\\| = {_joints(b1.get('target_mean_abs_u_Nm'))} Nm (the Table 2 ratio "
                f"times the proposed method's); achieved {_joints(b1.get('achieved_mean_abs_u_Nm'))} Nm, matched "
                f"{_joints(b1.get('matched'))}, {b1.get('tuning_runs')} runs."]
    if b4:
        out += ["", f"- **B4**: budget u total variation ≤ {_joints(b4.get('target_u_total_variation_Nm_per_s'))} "
                f"Nm/s (the proposed method's); chosen k1 = {_joints(b4.get('k1'))}, k2 = {_joints(b4.get('k2'))} "
                f"(φ_st = {_g(b4.get('phi_st_rad_s'))} rad/s); achieved total variation "
                f"{_joints(b4.get('achieved_u_total_variation_Nm_per_s'))} Nm/s, mean \\|e\\| "
                f"{_joints(b4.get('achieved_mean_abs_e_rad'))} rad; within budget {_joints(b4.get('within_budget'))}; "
                f"{b4.get('tuning_runs')} runs. Every run of its grid and bisections:", "",
                "| run | k1 | k2 | u total variation [Nm/s] | mean \\|e\\| [rad] | within budget |",
                "|---|---|---|---|---|---|"]
        target = b4.get("target_u_total_variation_Nm_per_s") or []
        for k, r in enumerate(b4.get("runs") or []):
            tv = r.get("u_total_variation_Nm_per_s") or []
            ok = [isinstance(v, int | float) and v <= t for v, t in zip(tv, target, strict=False)]
            out.append(f"| {k} | {_joints(r.get('k1'))} | {_joints(r.get('k2'))} | {_joints(tv)} | "
                       f"{_joints(r.get('mean_abs_e_rad'))} | {' / '.join('yes' if o else 'no' for o in ok)} |")
    return out
