"""Spec variants run side by side (issue 21, docs/simulation.md "Sensitivity" and "The paper as printed,
diagnosed"): what one change of the spec does to the proposed method's tracking.

A variant is an edit of the parsed TOML *document* of a shipped spec (dotted key → value, in the file's own
units), validated by the same loader and parameter rules every command applies (:func:`valid_spec`), so a
variant is exactly what a user would get by editing that line of the file. Two families:

* :func:`sensitivity_variants`: the reference spec with its sensors, the controller's sgn of (32), the
  sampling period or the collisions changed (ideal sensors are a run option, ``quantised=False``);
* the culprit table: every key in which ``specs/paper.toml`` differs from ``specs/reference.toml`` belongs to
  one printed element (:data:`ELEMENTS`, an erratum E* or ambiguity A* of docs/decisions.md); each element is
  switched on its own in both directions, and :func:`minimal_fixes` finds the fixes the paper cannot track
  without (backward elimination from the full set of fixes, each step one run).

Runs are the compiled loop on the spec's collision seed, so a table is reproducible bit for bit on any machine
(docs/simulation.md "Deterministic math"). The Markdown is written by :mod:`.sensitivity_report`.
"""

from __future__ import annotations

import copy
import json
import tomllib
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mrm_codegen.simulate import metrics as mx
from mrm_codegen.simulate.divergence import SimulationDiverged
from mrm_codegen.simulate.scenario import make_scenario
from mrm_codegen.spec import loader, shipped_spec_path
from mrm_codegen.spec.schema import Spec
from mrm_codegen.validation import check_parameters

Edits = Mapping[str, Any]

#: printed element → the document keys it sets (each key of the reference/paper difference in exactly one);
#: the E9 values enter the controller (``model``) and the simulated plant (``plant.compliance``) separately
ELEMENTS: dict[str, tuple[str, ...]] = {
    "E9 model": ("model.c_F", "model.e_F10"),
    "E9 plant": ("plant.compliance.c_F", "plant.compliance.e_F10"),
    "A10": ("interpretation.utility_u",),
    "A13 basis": ("interpretation.critic_basis",),
    "A13 init": ("interpretation.critic_init",),
    "E4": ("interpretation.u2_sgn",),
}
#: what each element is, as printed (the paper's choice; docs/decisions.md gives the reasons for the fix)
ELEMENT_TEXT = {
    "E9 model": "Table 1 compliance c_F = 83.5 1/Nm, e_F10 = 1.33 Nm/rad in the controller's (13)",
    "E9 plant": "the same Table 1 compliance in the simulated plant's encoder synthesis",
    "A10": "the utility (23) over the full u",
    "A13 basis": "plain Gaussian critic basis",
    "A13 init": "ŵ_c(0) = 0",
    "E4": "u_i2 of (71) without the sgn integral",
}
#: rows of two elements together (what paper.toml changes as one decision)
GROUPS: dict[str, tuple[str, ...]] = {"E9": ("E9 model", "E9 plant"), "A13": ("A13 basis", "A13 init")}
#: further rows of the paper-with-fixes table: A10 and A13 fixed together (issue 21 states their result)
FIXED_TOGETHER: tuple[str, ...] = ("A10 + A13",)


def expand(row: str) -> tuple[str, ...]:
    """The elements of a row name: an element, a group, or names joined by " + "."""
    return tuple(e for part in row.split(" + ") for e in GROUPS.get(part, (part,)))


def document(name: str) -> dict[str, Any]:
    """The parsed TOML document of a shipped spec (``reference.toml``, ``paper.toml``, ...)."""
    return tomllib.loads(shipped_spec_path(name).read_text(encoding="utf-8"))


def leaves(doc: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Dotted key → value of every non-table entry."""
    out: dict[str, Any] = {}
    for k, v in doc.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(leaves(v, key + "."))
        else:
            out[key] = v
    return out


def differences(a: Mapping[str, Any], b: Mapping[str, Any]) -> dict[str, tuple[Any, Any]]:
    """Dotted key → (value in a, value in b) where two documents differ, ``[meta]`` (names) excluded."""
    la, lb = leaves(a), leaves(b)
    keys = sorted((set(la) | set(lb)) - {k for k in set(la) | set(lb) if k.startswith("meta.")})
    return {k: (la.get(k), lb.get(k)) for k in keys if la.get(k) != lb.get(k)}


def edited(doc: Mapping[str, Any], edits: Edits) -> dict[str, Any]:
    """A deep copy of ``doc`` with each dotted key set (its table must exist)."""
    out = copy.deepcopy(dict(doc))
    for key, value in edits.items():
        *tables, last = key.split(".")
        node = out
        for t in tables:
            node = node[t]
        node[last] = copy.deepcopy(value)
    return out


def valid_spec(doc: Mapping[str, Any], source: str) -> Spec:
    """The spec of a document, through the loader's and the parameter rules (as ``load_valid_spec``)."""
    data = dict(doc)
    spec = loader.spec_from_dict(data, source=source)
    check_parameters(spec, source, data)
    return spec


@dataclass(frozen=True)
class Variant:
    key: str
    label: str
    base: str  # shipped spec file the edits apply to
    edits: tuple[tuple[str, Any], ...] = ()
    quantised: bool = True
    ablations: tuple[str, ...] = ()  # of the proposed method (docs/baseline.md B2); no baseline run then

    def document(self) -> dict[str, Any]:
        return edited(document(self.base), dict(self.edits))

    def spec(self) -> Spec:
        return valid_spec(self.document(), f"{self.base} [{self.key}]")


def sensitivity_variants(base: str = "reference.toml") -> list[Variant]:
    """The rows of the sensitivity table (docs/simulation.md "Sensitivity")."""
    d = leaves(document(base))
    bits, lines, v_s = d["plant.sensors.link_bits"], d["plant.sensors.motor_lines"], d["plant.friction.smoothing"]
    return [
        Variant("nominal", "nominal (the shipped spec)", base),
        Variant("ideal_sensors", "ideal sensors (no quantisation)", base, quantised=False),
        Variant("link_bits", f"link encoder {bits} → {bits + 4} bits", base, (("plant.sensors.link_bits", bits + 4),)),
        Variant("motor_lines", f"motor encoder {lines} → {16 * lines} lines (+4 bits)", base,
                (("plant.sensors.motor_lines", 16 * lines),)),
        Variant("encoders", "both encoders +4 bits", base,
                (("plant.sensors.link_bits", bits + 4), ("plant.sensors.motor_lines", 16 * lines))),
        Variant("sgn_smoothing", f"sgn of (32) smoothed as the plant's, tanh(v/{v_s})", base,
                (("interpretation.friction_sgn_smoothing", v_s),)),
        Variant("T_0.5ms", "T = 0.5 ms", base, (("controller.sample_period", "0.5 ms"),)),
        Variant("T_1ms", "T = 1 ms", base, (("controller.sample_period", "1 ms"),)),
        Variant("no_collisions", "no collisions", base, (("plant.collisions.mode", "none"),)),
        Variant("u3_off", "û3 off (ablation)", base, ablations=("u3",)),
        Variant("link_bits_u3_off", f"link encoder {bits + 4} bits, û3 off", base,
                (("plant.sensors.link_bits", bits + 4),), ablations=("u3",)),
    ]


def element_edits(names: Iterable[str], source: Mapping[str, Any]) -> tuple[tuple[str, Any], ...]:
    """The edits that give every key of the named elements its value in ``source`` (a parsed document)."""
    values = leaves(source)
    return tuple((k, values[k]) for name in names for k in ELEMENTS[name])


def culprit_variants(reference: str = "reference.toml",
                     paper: str = "paper.toml") -> tuple[list[Variant], list[Variant]]:
    """(reference with one printed element, paper with one element fixed); the first row of each is the
    unchanged spec. Fails when the two specs differ in a key no element names (a new difference needs a row)."""
    ref, pap = document(reference), document(paper)
    named = {k for keys in ELEMENTS.values() for k in keys}
    diff = set(differences(ref, pap))
    if diff != named:
        raise ValueError(f"{reference} vs {paper}: differing keys {sorted(diff - named)} are in no element, "
                         f"elements name keys {sorted(named - diff)} that do not differ")
    rows = {**{e: (e,) for e in ELEMENTS}, **GROUPS}
    printed = [Variant("reference", f"{reference} as shipped", reference)]
    printed += [Variant(f"+{k}", k, reference, element_edits(v, pap)) for k, v in rows.items()]
    fixed = [Variant("paper", f"{paper} as shipped", paper)]
    fixed += [Variant(f"-{k}", k, paper, element_edits(v, ref)) for k, v in rows.items()]
    fixed += [Variant(f"-{k}", k, paper, element_edits(expand(k), ref)) for k in FIXED_TOGETHER]
    return printed, fixed


# --------------------------------------------------------------------------------------------------
# runs


@dataclass
class Outcome:
    """One run's numbers (plant truth, :func:`mrm_codegen.simulate.metrics.joint_metrics`) or its divergence."""

    variant: Variant
    method: str
    joints: dict[str, dict[str, Any]] = field(default_factory=dict)
    checks: dict[str, Any] = field(default_factory=dict)
    diverged: dict[str, Any] | None = None
    n: int = 2  # joints

    def status(self, j: int) -> str | None:
        """The status of joint j (0-based): "diverged", "tracking lost" or None (a performance figure)."""
        if self.diverged is not None:
            return "diverged"
        return "tracking lost" if self.checks.get("tracking_lost", [False] * (j + 1))[j] else None

    @property
    def tracks(self) -> bool:
        return self.diverged is None and not any(self.checks.get("tracking_lost", []))


def _key(v: Variant, method: str, duration: float | None, gains: Sequence[float] | None) -> str:
    return json.dumps([v.document(), v.quantised, list(v.ablations), method, duration,
                       None if gains is None else list(gains)], sort_keys=True, default=str)


class Runner:
    """Runs variants (compiled loop, both cores) and remembers each result by what was run, so that a
    variant that reaches a document already run (a step of :func:`minimal_fixes`) is not run twice."""

    def __init__(self, duration: float | None = None, workers: int = 2,
                 progress: Callable[[str], None] | None = None) -> None:
        self.duration, self.workers, self.progress = duration, workers, progress
        self.cache: dict[str, Outcome] = {}
        self.runs = 0

    def run(self, variants: Sequence[Variant], method: str = "proposed",
            gains: Sequence[float] | None = None) -> list[Outcome]:
        from mrm_codegen.simulate.c_loop import compiled_loop, library_defaults, run_c

        todo = {}
        for v in variants:
            k = _key(v, method, self.duration, gains)
            if k not in self.cache and k not in todo:
                todo[k] = (v, make_scenario(v.spec(), method, self.duration, v.ablations, None,
                                            None if gains is None else tuple(gains), v.quantised))
        for _, s in todo.values():  # compile one after the other before the threads start
            compiled_loop(s.st, s.ps, s.method, library_defaults(s))

        def one(item: tuple[str, tuple[Variant, Any]]) -> tuple[str, Outcome]:
            k, (v, s) = item
            try:
                joints, checks = mx.joint_metrics(run_c(s, log_every=4))
                out = Outcome(v, method, joints, checks, n=s.st.n)
            except SimulationDiverged as exc:
                out = Outcome(v, method, diverged=exc.divergence.as_json(), n=s.st.n)
            if self.progress is not None:
                self.progress(f"{method} {v.base} [{v.key}]: {'tracks' if out.tracks else 'lost/diverged'}")
            return k, out

        with ThreadPoolExecutor(max_workers=self.workers) as pool:
            for k, out in pool.map(one, todo.items()):
                self.cache[k] = out
        self.runs += len(todo)
        return [self.cache[_key(v, method, self.duration, gains)] for v in variants]


def max_abs_e(o: Outcome) -> float:
    """The worse joint's largest |e| of the run (inf for a diverged run)."""
    return float("inf") if o.diverged is not None else float(np.nanmax(o.checks["max_abs_e"]))


@dataclass(frozen=True)
class Elimination:
    order: tuple[str, ...]  # the fixes in the order tried (least harmful printed element first)
    steps: tuple[tuple[str, bool, Outcome], ...]  # (fix tried removed, kept removed, the run without it)
    fixes: tuple[str, ...]  # the minimal set: the paper needs every one of them
    necessity: tuple[tuple[str, Outcome], ...]  # the paper with the minimal set but that one fix


def tracks(o: Outcome) -> bool:
    """Neither diverged nor lost tracking (the criterion of ``specs/paper_minfix.toml``)."""
    return o.tracks


def meets_steady_e_bound(o: Outcome, bound: float = 2e-3) -> bool:
    """Tracks, and the steady max |e| of every joint is below the paper's bound (Section IV: 2e-3 rad)."""
    vals = [m.get("steady_max_abs_e") for m in o.joints.values()]
    return o.tracks and bool(vals) and all(v is not None and v < bound for v in vals)


def minimal_fixes(runner: Runner, printed: Sequence[Outcome], reference: str = "reference.toml",
                  paper: str = "paper.toml", accept: Callable[[Outcome], bool] = tracks) -> Elimination:
    """Backward elimination: start from the paper with every element fixed (the reference's values) and drop
    the fixes one at a time, least harmful printed element first (the reference's max |e| with that element
    as printed, ``printed``: rows of :func:`culprit_variants`), keeping a fix dropped when the run is still
    ``accept``-ed (default: it tracks). Every fix left is then necessary: the paper with the others but not
    it fails ``accept`` (rerun as ``necessity``; the last step's run for most)."""
    harm = {o.variant.key[1:]: max_abs_e(o) for o in printed if o.variant.key[1:] in ELEMENTS}
    order = tuple(sorted(ELEMENTS, key=lambda e: (harm[e], list(ELEMENTS).index(e))))
    ref = document(reference)

    def paper_with(fixes: Iterable[str]) -> Variant:
        chosen = set(fixes)
        names = [e for e in ELEMENTS if e in chosen]
        return Variant("fixed: " + (", ".join(names) or "none"), "", paper, element_edits(names, ref))

    kept, steps = list(ELEMENTS), []
    for e in order:
        trial = [f for f in kept if f != e]
        out = runner.run([paper_with(trial)])[0]
        steps.append((e, accept(out), out))
        if accept(out):
            kept = trial
    necessity = tuple((e, runner.run([paper_with(f for f in kept if f != e)])[0]) for e in kept)
    return Elimination(order, tuple(steps), tuple(kept), necessity)


def minfix_document(fixes: Iterable[str], reference: str = "reference.toml", paper: str = "paper.toml") -> dict:
    """The paper's document with the named elements at the reference's values (what specs/paper_minfix.toml
    must equal up to ``[meta]`` and comments)."""
    return edited(document(paper), dict(element_edits(fixes, document(reference))))
